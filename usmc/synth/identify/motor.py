"""The DC motor and wheel as a usmc model (thesis eq 110-113), and its step response in closed form.

With the armature inductance neglected (eq 111 -> eq 112, i_a = (V - K_b psi_dot) / R_a), the
torque tau = K_t i_a (eq 110) at the duty cycle D of a driver on a supply V_s (V = V_s D, eq 113)
drives the wheel inertia J::

    J psi_ddot = K_t (V_s D - K_b psi_dot) / R_a - b_v psi_dot.

The thesis has no separate viscous friction: it is lumped into the back-emf term (the torque
of eq 110 "includes the viscous friction component"), so ``b_v`` defaults to 0.  As a
Lagrangian model: T = 1/2 J psi_dot^2, V = 0, B = K_t V_s / R_a, Cd = K_t K_b / R_a + b_v.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from usmc.models.library import MOTOR_MODEL, THESIS_MOTOR, dc_motor
from usmc.models.model import Model

__all__ = ["MOTOR_MODEL", "THESIS_MOTOR", "dc_motor_model", "step_response"]


@lru_cache(maxsize=1)
def dc_motor_model() -> Model:
    """The built-in ``dc-motor`` model (:func:`usmc.models.library.dc_motor`), derived once.

    Coordinate ``psi`` (wheel angle, rad), input ``D`` (duty cycle, -1..1), parameters ``J``
    (kg m^2), ``K_t`` (N m/A), ``K_b`` (V s/rad), ``R_a`` (ohm), ``V_s`` (V), ``b_v`` (N m s/rad).
    """
    return dc_motor()


def step_response(t, J, K_t, K_b, R_a, V, b_v=0.0) -> np.ndarray:
    """Wheel angle after a voltage step V at t = 0 from rest.

    Solving J psi_ddot + c psi_dot = K_t V / R_a with c = K_t K_b / R_a + b_v, psi(0) =
    psi_dot(0) = 0 gives psi_dot = w (1 - e^{-b1 t}) and::

        psi(t) = w (t - (1 - e^{-b1 t}) / b1),   b1 = c / J,   w = K_t V / (R_a c).

    With b_v = 0 this is eq 116 with b1 = K_t K_b / (R_a J), b2 = K_t / (J R_a) (eq 117) and
    w = V b2 / b1 = V / K_b, except that the exponential decays: eq 116 prints e^{+b1 t},
    which grows without bound instead of approaching the speed V / K_b.
    """
    t = np.asarray(t, dtype=float)
    c = K_t * K_b / R_a + b_v
    b1 = c / J
    w = K_t * V / (R_a * c)
    return w * (t + np.expm1(-b1 * t) / b1)
