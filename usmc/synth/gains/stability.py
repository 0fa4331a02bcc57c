"""Stability of the linearised closed loop, continuous and sampled (ZOH), with typed verdicts.

The plant linearised at the operating point, x_dot = A x + B u (thesis eq 78-79, 96), is closed
by the linearised *controller*: the law's input and its own state z (integrated free references,
adaptive estimates, thesis eq 38-43), both linearised by AD with respect to (x, z)::

    u = -K_x x - K_z z,        z_dot = Z_x x + Z_z z        (deviations from the operating point)

Continuous loop::

    d/dt [x; z] = [[A - B K_x, -B K_z], [Z_x, Z_z]] [x; z]

Sampled loop at rate 1/dt: the plant is discretised exactly with u held over the sample (ZOH),
Phi = e^{A dt}, Gamma = int_0^dt e^{A s} ds B, and the controller runs its own discrete update
z+ = z + dt z_dot (forward Euler, as :func:`usmc.synth.law.controller.step_function` does)::

    [x; z]+ = [[Phi - Gamma K_x, -Gamma K_z], [dt Z_x, I + dt Z_z]] [x; z]

Verdicts (:class:`Verdict`) use a tolerance relative to the largest |eigenvalue| (continuous:
``tol = RTOL * max(|lambda|)``; sampled: ``tol = RTOL * max(|z|)``): ``unstable`` when some
Re(lambda) > tol (|z| > 1 + tol), ``marginal`` when the worst one lies within tol of the
imaginary axis (unit circle), else ``stable``.  ``marginal`` covers the integrators of steady
motions (the rolling wheel's heading along its path); a repeated eigenvalue on the boundary is
reported as marginal although a Jordan block of it grows linearly.
"""

from __future__ import annotations

import cmath
from dataclasses import dataclass, replace
from enum import Enum
from typing import Protocol, Sequence

import numpy as np
from scipy.linalg import expm

#: Relative tolerance of the verdicts (see module docstring).  Eigenvalues are computed to about
#: eps ||A||; a double eigenvalue at the boundary (a position integrator behind a velocity one)
#: is perturbed by about sqrt(eps ||A||), which 1e-6 of the largest |eigenvalue| covers.
RTOL = 1e-6

#: Eigenvector entries below this fraction of the largest one are left out of :attr:`Mode.vector`.
SIGNIFICANT = 0.05


class Verdict(str, Enum):
    """Stability verdict of a linearised loop (tolerances in the module docstring)."""

    STABLE = "stable"
    MARGINAL = "marginal"
    UNSTABLE = "unstable"


@dataclass(frozen=True)
class Mode:
    """One eigen-mode of a closed loop.

    Attributes
    ----------
    eigenvalue : complex
        lambda (continuous) or z (sampled).
    frequency : float or None
        Natural frequency |s| [rad/s] of s = lambda, or of the continuous equivalent
        s = log(z) / dt of a sampled eigenvalue (None for z = 0).
    damping : float or None
        Damping ratio -Re(s) / |s| (None when s = 0 or z = 0).
    vector : dict
        {state name: complex}: the eigenvector's significant entries (|v_i| >= 5 % of the largest),
        scaled so that the largest entry is 1.
    """

    eigenvalue: complex
    frequency: float | None
    damping: float | None
    vector: dict

    def to_dict(self) -> dict:
        """JSON-ready: complex numbers as [re, im]."""
        return {
            "eigenvalue": _pair(self.eigenvalue),
            "frequency": self.frequency,
            "damping": self.damping,
            "eigenvector": {k: _pair(v) for k, v in self.vector.items()},
        }

    def describe(self) -> str:
        """One line: eigenvalue, frequency, damping and the eigenvector in state names."""
        lam = self.eigenvalue
        text = f"{lam.real:.4g} {'+' if lam.imag >= 0 else '-'} {abs(lam.imag):.4g}j"
        if self.frequency is not None:
            text += f" ({self.frequency:.4g} rad/s"
            text += f", damping {self.damping:.3g})" if self.damping is not None else ")"
        parts = [f"{k} {_fmt_complex(v)}" for k, v in self.vector.items()]
        return text + ", eigenvector " + ", ".join(parts)


@dataclass(frozen=True)
class LoopStability:
    """Eigenvalues and verdict of a continuous or sampled closed loop.

    Attributes
    ----------
    eigenvalues : (N,) complex array
    verdict : Verdict
    worst_mode : Mode
        Largest real part (continuous) or largest modulus (sampled).
    names : tuple of str
        Names of the loop's states (plant state, then controller state).
    spectral_radius : float or None
        max |z| (sampled loops only).
    rate : float or None
        Sample rate [Hz] (sampled loops only).
    passive : tuple of str
        States left out because nothing depends on them (positions set by an outer loop).
    """

    eigenvalues: np.ndarray
    verdict: Verdict
    worst_mode: Mode | None
    names: tuple
    spectral_radius: float | None = None
    rate: float | None = None
    passive: tuple = ()

    @property
    def sampled(self) -> bool:
        return self.rate is not None

    def to_dict(self) -> dict:
        """The ``closed_loop`` / ``sampled`` data of gains.json (eigenvalues as sorted [re, im])."""
        out: dict = {}
        if self.sampled:
            out["rate"] = self.rate
        out["eigenvalues"] = complex_pairs(self.eigenvalues)
        if self.sampled:
            out["spectral_radius"] = self.spectral_radius
        out["verdict"] = self.verdict.value
        out["worst_mode"] = None if self.worst_mode is None else self.worst_mode.to_dict()
        out["passive_states"] = list(self.passive)
        return out

    def describe(self) -> str:
        """One line: the verdict and the worst mode."""
        if self.sampled:
            rho = self.spectral_radius
            head = f"sampled loop at {self.rate:g} Hz: {self.verdict.value} (spectral radius {rho:.6g})"
        else:
            head = f"continuous closed loop: {self.verdict.value}"
        if self.worst_mode is not None:
            head += "; worst mode " + self.worst_mode.describe()
        if self.passive:
            head += f" ({', '.join(self.passive)} left to the outer loop)"
        return head


@dataclass(frozen=True)
class ControllerLinearization:
    """The controller linearised at the operating point (see module docstring).

    Attributes
    ----------
    K_x : (m, 2n) array
        -du/dx.
    K_z : (m, nz) array
        -du/dz.
    Z_x : (nz, 2n) array
        d z_dot / dx.
    Z_z : (nz, nz) array
        d z_dot / dz.
    z_names : tuple of str
    """

    K_x: np.ndarray
    K_z: np.ndarray
    Z_x: np.ndarray
    Z_z: np.ndarray
    z_names: tuple = ()

    @property
    def finite(self) -> bool:
        return all(bool(np.all(np.isfinite(a))) for a in (self.K_x, self.K_z, self.Z_x, self.Z_z))

    @staticmethod
    def static(K) -> ControllerLinearization:
        """u = -K x without controller state."""
        K = np.atleast_2d(np.asarray(K, float))
        m, nx = K.shape
        return ControllerLinearization(K, np.zeros((m, 0)), np.zeros((0, nx)), np.zeros((0, 0)))


def zoh(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: (Phi, Gamma) = (e^{A dt}, int_0^dt e^{A s} ds B).

    Both from one matrix exponential, expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]
    (``scipy.linalg.expm``).
    """
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    n, m = B.shape
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = A, B
    E = expm(Mx * dt)
    return E[:n, :n], E[:n, n:]


def spectral_radius(A, B, K, dt) -> float:
    """Spectral radius of the sampled (ZOH) linearised loop x+ = (Phi - Gamma K) x."""
    Phi, Gam = zoh(A, B, dt)
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gam @ np.atleast_2d(K)))))


def continuous_closed_loop(A, B, ctrl: ControllerLinearization) -> np.ndarray:
    """[[A - B K_x, -B K_z], [Z_x, Z_z]]."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    return np.block([[A - B @ ctrl.K_x, -B @ ctrl.K_z], [ctrl.Z_x, ctrl.Z_z]])


class HeldInput(Protocol):
    """An actuator between the held controller output and the plant (duty-cycle motors, eq 110-113).

    ``plant(A, B)`` is the plant seen by the held input, ``v_gain(K)`` the feedback of the held
    input that the law's torque gain K implies, ``Omega`` the speed map d omega_m / dx.
    """

    Omega: np.ndarray

    def plant(self, A, B) -> tuple[np.ndarray, np.ndarray]: ...

    def v_gain(self, K) -> np.ndarray: ...


def sampled_closed_loop(
    A, B, ctrl: ControllerLinearization, dt: float, delay: int = 0, motor: HeldInput | None = None
) -> np.ndarray:
    """The sampled closed loop (module docstring), through held-input motors and a delay if given.

    Without delay::

        [x; z]+ = [[Phi - Gamma K_x, -Gamma K_z], [dt Z_x, I + dt Z_z]] [x; z]

    With a one-sample computation delay (``delay = 1``) the input computed at k is applied at
    k + 1, and the state is [x; z; u_{k-1}]::

        x+ = Phi x + Gamma u_{k-1},  z+ = z + dt (Z_x x + Z_z z),  u_k = -(K_x x + K_z z).

    With ``motor`` the held quantity is the motors' input and the plant and gain are those
    :class:`HeldInput` gives.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    if motor is not None:
        A, B = motor.plant(A, B)
        ctrl = replace(ctrl, K_x=motor.v_gain(ctrl.K_x))
    Phi, Gam = zoh(A, B, dt)
    n, m = Gam.shape
    nz = ctrl.Z_z.shape[0]
    if not delay:
        return np.block([[Phi - Gam @ ctrl.K_x, -Gam @ ctrl.K_z], [dt * ctrl.Z_x, np.eye(nz) + dt * ctrl.Z_z]])
    return np.block(
        [
            [Phi, np.zeros((n, nz)), Gam],
            [dt * ctrl.Z_x, np.eye(nz) + dt * ctrl.Z_z, np.zeros((nz, m))],
            [-ctrl.K_x, -ctrl.K_z, np.zeros((m, m))],
        ]
    )


def active_states(A, ctrl: ControllerLinearization, motor: HeldInput | None = None, delay: int = 0) -> list[int]:
    """Indices of the loop's states whose modes the loop owns.

    A plant state that nothing depends on (a zero column of A, K_x, Z_x and of the motors'
    speed map, such as a tracked position that a navigational loop sets) only integrates the
    others: the loop is block triangular, that state adds an eigenvalue 0 (1 when sampled) that
    belongs to the outer loop, and the other eigenvalues are those of the remaining states.
    """
    A = np.asarray(A, float)
    n, nz, m = A.shape[0], ctrl.Z_z.shape[0], ctrl.K_x.shape[0]
    cols = [A, ctrl.K_x, ctrl.Z_x] + ([motor.Omega] if motor is not None else [])
    keep = [j for j in range(n) if any(np.any(M[:, j]) for M in cols)]
    return keep + list(range(n, n + nz)) + (list(range(n + nz, n + nz + m)) if delay else [])


def continuous_loop(A_cl, names: Sequence[str]) -> LoopStability:
    """Eigenvalues, verdict and worst mode of d/dt x = A_cl x."""
    A_cl = np.atleast_2d(np.asarray(A_cl, float))
    w, V = np.linalg.eig(A_cl)
    if not w.size:
        return LoopStability(w, Verdict.STABLE, None, tuple(names))
    tol = RTOL * float(np.max(np.abs(w)))
    worst = int(np.lexsort((w.imag, w.real))[-1])  # largest real part, positive imaginary part first
    re = float(w[worst].real)
    verdict = Verdict.UNSTABLE if re > tol else Verdict.MARGINAL if re >= -tol else Verdict.STABLE
    return LoopStability(w, verdict, _mode(w[worst], w[worst], V[:, worst], names), tuple(names))


def spectral_radius_verdict(rho: float) -> Verdict:
    """The verdict of a sampled loop of spectral radius ``rho`` (module docstring's tolerance)."""
    tol = RTOL * max(rho, 1.0)
    return Verdict.UNSTABLE if rho > 1 + tol else Verdict.MARGINAL if rho >= 1 - tol else Verdict.STABLE


def sampled_loop(Phi_cl, rate: float, names: Sequence[str]) -> LoopStability:
    """Eigenvalues, spectral radius, verdict and worst mode of x+ = Phi_cl x at ``rate`` [Hz]."""
    Phi_cl = np.atleast_2d(np.asarray(Phi_cl, float))
    w, V = np.linalg.eig(Phi_cl)
    if not w.size:
        return LoopStability(w, Verdict.STABLE, None, tuple(names), 0.0, float(rate))
    rho = float(np.max(np.abs(w)))
    worst = int(np.lexsort((w.imag, np.abs(w)))[-1])
    verdict = spectral_radius_verdict(rho)
    z = complex(w[worst])
    s = cmath.log(z) * rate if z != 0 else None
    return LoopStability(w, verdict, _mode(z, s, V[:, worst], names), tuple(names), rho, float(rate))


def loops(
    A,
    B,
    ctrl: ControllerLinearization,
    rate: float | None,
    state: Sequence[str],
    motor: HeldInput | None = None,
    delay: int = 0,
):
    """(continuous LoopStability, sampled LoopStability or None) of a plant closed by a controller.

    Both on :func:`active_states`; the states left out are named in ``LoopStability.passive``.
    The continuous loop has no motors: with exact back-emf compensation the duty map cancels
    the motors in continuous time.  The sampled loop runs through them and the delay.
    """
    m = ctrl.K_x.shape[0]
    names = tuple(state) + tuple(ctrl.z_names) + (tuple(f"u_prev[{j}]" for j in range(m)) if delay else ())
    keep_c = active_states(A, ctrl)
    passive_c = tuple(names[j] for j in range(len(state)) if j not in keep_c)
    A_cl = continuous_closed_loop(A, B, ctrl)[np.ix_(keep_c, keep_c)]
    cont = replace(continuous_loop(A_cl, [names[j] for j in keep_c]), passive=passive_c)
    if rate is None:
        return cont, None
    keep_s = active_states(A, ctrl, motor, delay)
    passive_s = tuple(names[j] for j in range(len(state)) if j not in keep_s)
    Phi_cl = sampled_closed_loop(A, B, ctrl, 1.0 / rate, delay, motor)[np.ix_(keep_s, keep_s)]
    samp = replace(sampled_loop(Phi_cl, rate, [names[j] for j in keep_s]), passive=passive_s)
    return cont, samp


def loop_spectral_radius(A, B, ctrl: ControllerLinearization, rate: float, delay: int = 0, motor=None) -> float:
    """rho of :func:`sampled_closed_loop` on :func:`active_states` at ``rate`` [Hz]."""
    keep = active_states(A, ctrl, motor, delay)
    M = sampled_closed_loop(A, B, ctrl, 1.0 / float(rate), delay, motor)[np.ix_(keep, keep)]
    return float(np.max(np.abs(np.linalg.eigvals(M)))) if keep else 0.0


def loop_reference(law, x0, X, columns: Sequence[str]):
    """The law's reference r about the operating point x0 for the state symbols X.

    Tracked desired values are held at x0, except for state columns not in ``columns`` (owned
    by an outer loop, thesis after eq 98: psi_d = psi), which follow the actual state; higher
    derivatives are 0; ``trajectory`` free references are held at x0.
    """
    import casadi as ca

    from usmc.synth.motion.trajectory import ORDER

    model = law.model
    n = model.n
    x0 = np.asarray(x0, float)
    dx = X - x0
    r = []
    for level in range(ORDER):
        for c in law.tracked:
            i = model.coordinates.index(c)
            if level == 0:
                r.append(x0[i] + (dx[i] if c not in columns else 0))
            elif level == 1:
                r.append(x0[n + i] + (dx[n + i] if c + "_dot" not in columns else 0))
            else:
                r.append(ca.SX(0))
    if law.free_reference == "trajectory":
        r += [ca.SX(x0[model.coordinates.index(c)]) for c in law.free]
        r += [ca.SX(x0[n + model.coordinates.index(c)]) for c in law.free]
    return ca.vertcat(*r)


def linearize_law(law, x0, z0, p, k, columns: Sequence[str]) -> ControllerLinearization:
    """Linearise the law's outputs ``u`` and ``z_dot`` in (x, z) at (x0, z0), by AD.

    The references are those of :func:`usmc.synth.gains.match.linearized_gain_function`:
    tracked desired values held at x0, except for state columns not in ``columns`` (owned by an
    outer loop), which follow the actual state; higher derivatives 0.
    """
    import casadi as ca

    model = law.model
    n = model.n
    x0 = np.asarray(x0, float)
    X = ca.SX.sym("x", 2 * n)
    Z = ca.SX.sym("z", law.nz)
    out = law.function(
        x=X, r=loop_reference(law, x0, X, columns), z=Z, k=ca.DM(np.asarray(k, float)), p=ca.DM(np.asarray(p, float))
    )
    u, zdot = out["u"], out["z_dot"]
    J = ca.Function("J", [X, Z], [ca.jacobian(u, X), ca.jacobian(u, Z), ca.jacobian(zdot, X), ca.jacobian(zdot, Z)])
    Ju_x, Ju_z, Jz_x, Jz_z = (np.array(a, dtype=float) for a in J(x0, np.asarray(z0, float)))
    m, nz = u.shape[0], law.nz
    return ControllerLinearization(
        -Ju_x.reshape(m, 2 * n),
        -Ju_z.reshape(m, nz),
        Jz_x.reshape(nz, 2 * n),
        Jz_z.reshape(nz, nz),
        tuple(law.z_names),
    )


def complex_pairs(values) -> list:
    """Complex values as [[re, im], ...] sorted by (re, im)."""
    return [_pair(v) for v in sorted(np.asarray(values, complex).ravel(), key=lambda c: (c.real, c.imag))]


def _pair(v) -> list:
    v = complex(v)
    return [float(v.real), float(v.imag)]


def _fmt_complex(v: complex) -> str:
    if abs(v.imag) <= 1e-9 * max(abs(v), 1e-300):
        return f"{v.real:.3g}"
    return f"{v.real:.3g}{'+' if v.imag >= 0 else '-'}{abs(v.imag):.3g}j"


def _mode(eigenvalue, s, vec, names) -> Mode:
    vec = np.asarray(vec, complex)
    j = int(np.argmax(np.abs(vec)))
    vec = vec / vec[j] if abs(vec[j]) > 0 else vec
    big = np.abs(vec) >= SIGNIFICANT
    vector = {names[i]: complex(vec[i]) for i in range(len(vec)) if big[i]}
    if s is None or not np.isfinite(s):
        return Mode(complex(eigenvalue), None, None, vector)
    s = complex(s)
    freq = abs(s)
    damping = -s.real / freq if freq > 0 else None
    return Mode(complex(eigenvalue), float(freq), None if damping is None else float(damping), vector)


__all__ = [
    "RTOL",
    "ControllerLinearization",
    "LoopStability",
    "Mode",
    "Verdict",
    "continuous_closed_loop",
    "continuous_loop",
    "linearize_law",
    "loops",
    "loop_spectral_radius",
    "active_states",
    "sampled_closed_loop",
    "sampled_loop",
    "spectral_radius",
    "zoh",
]
