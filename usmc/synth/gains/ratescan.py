"""The slowest sample rate at which the sampled closed loop is still stable.

The loop is the plant's linearisation closed by the linearised controller (its own state
included, :mod:`usmc.synth.gains.stability`), sampled with a zero-order hold at rate f = 1 / T,
through the design's duty-cycle motors when it has them (:mod:`usmc.synth.gains.lqr`: the
held input is v = g D, the plant between samples x_dot = (A - B c Omega) x + B v, the law's
torque gain K_x acting as K_x - c Omega on v), and with a one-sample delay when ``delay = 1``
(state [x; z; u_{k-1}])::

    x+ = Phi x + Gamma u_{k-1},  z+ = z + T (Z_x x + Z_z z),  u_k = -(K_v x + K_z z).

States that nothing feeds back (a zero column of A, K_x, Z_x and of the motors' Omega, such as
the tracked positions a navigational loop sets) only integrate the others: their eigenvalue is
exactly 1 at every rate and belongs to the outer loop, so they are left out of rho.

rho(f) is not monotone in f in general (an unstable continuous loop can be stabilised by a
slow enough hold only in a window, and lightly damped modes alias).  The scan therefore
evaluates rho on a log-spaced grid of the bracket first and bisects only the *last* change
from unstable to stable: the answer f* is the slowest rate above which every grid rate is
stable (rho < 1), to a relative tolerance of the bisection.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from usmc.synth.gains.lqr import MotorLoop, motor_loop
from usmc.synth.gains.stability import ControllerLinearization, sampled_closed_loop, zoh


def loop_matrix(A, B, ctrl: ControllerLinearization, rate: float, delay: int = 0, motor: MotorLoop | None = None):
    """The sampled closed loop at ``rate`` Hz (module docstring)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    if motor is not None:
        A, B = motor.plant(A, B)
        ctrl = replace(ctrl, K_x=motor.v_gain(ctrl.K_x))
    dt = 1.0 / float(rate)
    if not delay:
        return sampled_closed_loop(A, B, ctrl, dt)
    Phi, Gam = zoh(A, B, dt)
    n, m = Gam.shape
    nz = ctrl.Z_z.shape[0]
    return np.block(
        [
            [Phi, np.zeros((n, nz)), Gam],
            [dt * ctrl.Z_x, np.eye(nz) + dt * ctrl.Z_z, np.zeros((nz, m))],
            [-ctrl.K_x, -ctrl.K_z, np.zeros((m, m))],
        ]
    )


def fed_back_states(A, ctrl: ControllerLinearization, motor: MotorLoop | None = None, delay: int = 0) -> list:
    """Indices of the loop's states that count in rho (module docstring: passive ones dropped)."""
    A = np.asarray(A, float)
    n, nz, m = A.shape[0], ctrl.Z_z.shape[0], ctrl.K_x.shape[0]
    cols = [A, ctrl.K_x, ctrl.Z_x] + ([motor.Omega] if motor is not None else [])
    keep = [j for j in range(n) if any(np.any(M[:, j]) for M in cols)]
    return keep + list(range(n, n + nz)) + (list(range(n + nz, n + nz + m)) if delay else [])


def loop_spectral_radius(A, B, ctrl, rate, delay=0, motor=None) -> float:
    """rho of :func:`loop_matrix` on :func:`fed_back_states`."""
    keep = fed_back_states(A, ctrl, motor, delay)
    M = loop_matrix(A, B, ctrl, rate, delay, motor)[np.ix_(keep, keep)]
    return float(np.max(np.abs(np.linalg.eigvals(M)))) if keep else 0.0


@dataclass(frozen=True)
class RateScan:
    """Result of :func:`min_stable_rate`.

    Attributes
    ----------
    min_stable_rate : float or None
        f* [Hz]: every grid rate at or above it is stable; None when the fastest rate of the
        bracket is not stable.
    bracket : (float, float)
        The rates scanned [Hz].
    rates, spectral_radius : lists
        The grid and rho on it.
    stable_everywhere : bool
        Every grid rate is stable (then f* is the bracket's low end, a bound, not a boundary).
    reason : str
    """

    min_stable_rate: float | None
    bracket: tuple
    rates: list
    spectral_radius: list
    stable_everywhere: bool
    reason: str = ""

    def to_dict(self) -> dict:
        return {
            "min_stable_rate": self.min_stable_rate,
            "bracket": list(self.bracket),
            "stable_everywhere": self.stable_everywhere,
            "reason": self.reason,
        }


def min_stable_rate(rho, low: float = 1.0, high: float = 10000.0, points: int = 80, rtol: float = 1e-9) -> RateScan:
    """The slowest rate above which ``rho(rate) < 1`` on the whole grid (module docstring).

    Parameters
    ----------
    rho : callable
        rate [Hz] -> spectral radius of the sampled loop.
    low, high : float
        Bracket [Hz].
    points : int
        Log-spaced grid points of the first scan.
    rtol : float
        Relative width of the final bisection interval.
    """
    if not (0 < low < high):
        raise ValueError(f"rate scan: bracket must satisfy 0 < low < high (got {low}, {high})")
    rates = np.geomspace(low, high, points)
    radii = np.array([rho(f) for f in rates])
    stable = radii < 1.0
    out = dict(bracket=(float(low), float(high)), rates=rates.tolist(), spectral_radius=radii.tolist())
    if not stable[-1]:
        return RateScan(None, stable_everywhere=False, reason=f"unstable at {high:g} Hz (rho {radii[-1]:.6g})", **out)
    if np.all(stable):
        return RateScan(float(low), stable_everywhere=True, reason="stable at every rate of the bracket", **out)
    i = int(np.nonzero(~stable)[0][-1])  # the last unstable grid rate; i + 1 is stable
    a, b = float(rates[i]), float(rates[i + 1])
    while b - a > rtol * b:
        mid = float(np.sqrt(a * b))
        if rho(mid) < 1.0:
            b = mid
        else:
            a = mid
    return RateScan(b, stable_everywhere=False, reason=f"unstable at {a:.6g} Hz, stable at {b:.6g} Hz", **out)


def synthesis_loop(syn):
    """(A, B, ControllerLinearization, MotorLoop or None, delay) of a synthesis' running loop.

    The plant is the design's model linearised where :mod:`usmc.synth.pipeline` judges the
    loop; the controller is linearised there with its own parameters.
    """
    from usmc.models.linearise import linearize
    from usmc.synth.gains.stability import linearize_law
    from usmc.synth.pipeline import loop_columns, loop_operating_point

    design, law = syn.design, syn.law
    at = design.match.at if design.match else {}
    columns = tuple(design.match.columns) if design.match else tuple(design.controller_model().state)
    loop_at = loop_operating_point(design, at)
    plant = linearize(design.model, loop_at)
    x_loop = plant.x0 if loop_at != at else syn.x0
    z_loop = law.initial_state(x_loop, syn.p, design.free_value)
    ctrl = linearize_law(law, x_loop, z_loop, syn.p, syn.k, loop_columns(design, columns))
    delay = int(getattr(design.match, "delay", 0) or 0) if design.match else 0
    return plant.A, plant.B, ctrl, motor_loop(design, x_loop), delay


def rate_scan(syn, low: float = 1.0, high: float = 10000.0, points: int = 80) -> RateScan:
    """:func:`min_stable_rate` of a synthesis' loop (motors and delay of its design)."""
    A, B, ctrl, motor, delay = synthesis_loop(syn)
    return min_stable_rate(lambda f: loop_spectral_radius(A, B, ctrl, f, delay, motor), low, high, points)
