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

from dataclasses import dataclass

import numpy as np

from usmc.synth.gains.lqr import motor_loop
from usmc.synth.gains.stability import active_states, loop_spectral_radius, sampled_closed_loop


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
    return RateScan(b, stable_everywhere=False, reason=f"unstable just below, bisected to {b - a:.2g} Hz", **out)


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


#: The loop matrix and the states counted in rho, under the names this module had.
loop_matrix = sampled_closed_loop
fed_back_states = active_states
