"""The linear discrete observer of a wheel's angle and speed from quantised encoder counts.

The wheel (angle, speed) is modelled as a double integrator sampled at dt,

    x_k = A x_{k-1} + w_{k-1},   A = [[1, dt], [0, 1]],   y_k = C x_k + n_k,   C = [1, 0],

with y the encoder's angle (counts times one count, 2 pi / (counts per revolution x gear ratio)
rad of the wheel), n its quantisation error, and w what the acceleration a adds over a sample
(|w| <= (a_max dt^2 / 2, a_max dt)).  The observer predicts and corrects,

    x^-_k = A x_{k-1},   x_k = x^-_k + L (y_k - C x^-_k),

so its error e = x - x_hat obeys e_k = F e_{k-1} + (I - L C) w_{k-1} - L n_k, F = (I - L C) A.
F's characteristic polynomial is z^2 - (2 - l1 - l2 dt) z + (1 - l1), so poles p1, p2 give

    l1 = 1 - p1 p2,   l2 = (1 - p1)(1 - p2) / dt;

or L is the steady-state Kalman gain for the acceleration as white noise held over a sample
(process covariance sigma_a^2 G G^T, G = (dt^2 / 2, dt)) and the reading's variance
(sigma_c x one count)^2, sigma_c = 1 / sqrt(12) counts by default (uniform quantisation),
from the discrete algebraic Riccati equation (scipy ``solve_discrete_are``).

Bound on the speed error (:meth:`EncoderObserver.speed_error_bound`): from rest with a correct
start, e is the convolution of the impulse responses h = F^j (I - L C) and g = F^j L with w and
n, so with |a| <= a_max and a floor quantiser (n = -q/2 + n', |n'| <= q/2)

    |e_speed| <= a_max (dt^2 / 2 sum|h_21| + dt sum|h_22|) + q / 2 (sum|g_2| + max_k |sum_{j<=k} g_2|).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

#: Terms of the impulse responses summed by the bound (the error poles are inside the unit disc).
_HORIZON = 20000


def gain_from_poles(p1: float, p2: float, dt: float) -> np.ndarray:
    """L placing the error dynamics' poles at p1, p2 (module docstring)."""
    return np.array([1.0 - p1 * p2, (1.0 - p1) * (1.0 - p2) / dt])


def kalman_gain(sigma_a: float, sigma_y: float, dt: float) -> np.ndarray:
    """Steady-state Kalman gain of the sampled double integrator (module docstring)."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    C = np.array([[1.0, 0.0]])
    G = np.array([[dt * dt / 2.0], [dt]])
    Q = sigma_a**2 * (G @ G.T)
    R = np.array([[sigma_y**2]])
    P = solve_discrete_are(A.T, C.T, Q, R)  # prior covariance
    return (P @ C.T / (C @ P @ C.T + R)).ravel()


@dataclass(frozen=True)
class EncoderObserver:
    """The observer of one wheel: gain L, sample time dt, one count q [rad]."""

    L: np.ndarray
    dt: float
    count: float

    @classmethod
    def from_spec(cls, spec, dt: float) -> "EncoderObserver":
        """From an :class:`~usmc.synth.design.estimation.EstimationSpec` at sample time dt."""
        q = spec.count
        if spec.poles is not None:
            L = gain_from_poles(spec.poles[0], spec.poles[1], dt)
        else:
            sigma_y = (spec.count_noise if spec.count_noise is not None else 1.0 / math.sqrt(12.0)) * q
            L = kalman_gain(spec.acceleration_noise, sigma_y, dt)
        return cls(np.asarray(L, dtype=float), float(dt), float(q))

    @property
    def A(self) -> np.ndarray:
        return np.array([[1.0, self.dt], [0.0, 1.0]])

    @property
    def F(self) -> np.ndarray:
        """The error dynamics (I - L C) A."""
        return (np.eye(2) - np.outer(self.L, [1.0, 0.0])) @ self.A

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.F)

    def step(self, x, y):
        """x_k from x_{k-1} (SX or numbers, 2 entries) and the reading y_k [rad]."""
        pred = ca.mtimes(ca.DM(self.A), x)
        return pred + ca.DM(self.L) * (y - pred[0])

    def function(self) -> ca.Function:
        """``encoder(x, y) -> x_next`` for one wheel."""
        x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
        return ca.Function("encoder", [x, y], [self.step(x, y)], ["x", "y"], ["x_next"])

    def speed_error_bound(self, a_max: float) -> float:
        """Bound on |speed error| [rad/s] for |acceleration| <= a_max from a correct start (docstring)."""
        F = self.F
        ILC = np.eye(2) - np.outer(self.L, [1.0, 0.0])
        h21 = h22 = g_abs = 0.0
        g_sum, g_peak = 0.0, 0.0
        Fj = np.eye(2)
        for _ in range(_HORIZON):
            h = Fj @ ILC
            g = (Fj @ self.L)[1]
            h21, h22, g_abs = h21 + abs(h[1, 0]), h22 + abs(h[1, 1]), g_abs + abs(g)
            g_sum += g
            g_peak = max(g_peak, abs(g_sum))
            Fj = F @ Fj
        dt = self.dt
        return a_max * (dt * dt / 2.0 * h21 + dt * h22) + self.count / 2.0 * (g_abs + g_peak)
