"""DC motors driven by a duty cycle (thesis eq 110-113): torque to duty and back.

The motor speeds of ``[actuator] speed`` are parsed once, when the design is built
(:func:`speed_function`, kept as ``Design.motor_speed``); :meth:`Actuator.of` only reads the
constants at a parameter vector.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from usmc.errors import DesignError, ExpressionError
from usmc.models.expr import parse_expression
from usmc.synth.design.spec import DutyLaw

#: The motor constants, in the order of the loop Functions' actuator vectors.
CONSTANTS = ("K_t", "K_b", "R_a", "V_s")


def speed_function(spec, model) -> ca.Function:
    """``omega_m(x)``: the motor speeds of ``[actuator] speed`` (one per input) as one Function."""
    names = model.symbols.names()
    exprs = []
    for inp in model.inputs:
        try:
            exprs.append(parse_expression(spec.speed[inp], names))
        except ExpressionError as err:
            raise DesignError(f"actuator.speed.{inp}: position {err.position}: {err.message}") from None
    s = model.symbols
    return ca.Function("omega_m", [ca.vertcat(s.q, s.q_dot)], [ca.vertcat(*exprs)], ["x"], ["omega"])


@dataclass(frozen=True)
class Actuator:
    """DC-motor model of one design (see module docstring)."""

    speed: ca.Function
    K_t: float
    K_b: float
    R_a: float
    V_s: float
    duty: DutyLaw = DutyLaw.MOTOR_INVERSE

    @classmethod
    def of(cls, design, p) -> "Actuator":
        """The design's motors with the constants of ``[actuator]``, else of the parameters ``p``."""
        spec, model = design.actuator, design.model
        par = dict(zip(model.parameters, p))
        const = {k: getattr(spec, k) if getattr(spec, k) is not None else par.get(k) for k in CONSTANTS}
        missing = [k for k, v in const.items() if v is None]
        if missing:
            raise DesignError(f"actuator: needs {', '.join(missing)} (as model parameters or in [actuator])")
        K_t, K_b, R_a, V_s = (float(const[k]) for k in CONSTANTS)  # type: ignore[arg-type]
        return cls(design.motor_speed, K_t, K_b, R_a, V_s, spec.duty)

    def with_constants(self, c) -> "Actuator":
        """The actuator with its constants (K_t, K_b, R_a, V_s) replaced by the symbols ``c``."""
        return replace(self, **{k: c[i] for i, k in enumerate(CONSTANTS)})

    def constants(self) -> np.ndarray:
        """(K_t, K_b, R_a, V_s)."""
        return np.array([float(getattr(self, k)) for k in CONSTANTS])

    def duty_cycle(self, tau, omega):
        """D from the commanded torque, saturated at +-1."""
        if self.duty is DutyLaw.SCALED_BACK_EMF:
            D = self.R_a / (self.K_t * self.V_s) * (tau + omega * self.K_b)
        else:
            D = (self.R_a * tau / self.K_t + self.K_b * omega) / self.V_s
        return ca.fmin(1.0, ca.fmax(-1.0, D))

    def torque(self, D, omega):
        return self.K_t * (self.V_s * D - self.K_b * omega) / self.R_a
