"""Actuators: the law's torque to what the hardware takes, and back to the plant's torque.

Three kinds (``[actuator] type``, docs/export.md), per input:

* ``torque``: the hardware takes a torque; the command is sat(tau, limit), the plant's torque.
* ``dc-motor`` (thesis eq 110-113): a duty cycle D = sat((R_a tau / K_t + K_b omega_m) / V_s)
  (or the scaled back-emf law), and the motor's torque K_t (V_s D - K_b omega_m) / R_a.
* ``pwm``: the DC motor's duty as a signed PWM count n = round(counts D), zero where
  |n| < dead_band; the plant's duty is n / counts.

:meth:`Actuator.command` is what the exported step outputs; :meth:`Actuator.duty_cycle` is what
the plant holds over a sample (the torque, D, or n / counts), :meth:`Actuator.torque` the
plant's torque from it.  The motor speeds of ``[actuator] speed`` are parsed once, when the
design is built (:func:`speed_function`, kept as ``Design.motor_speed``); :meth:`Actuator.of`
only reads the constants at a parameter vector.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from usmc.errors import DesignError, ExpressionError
from usmc.models.expr import parse_expression
from usmc.synth.design.spec import ActuatorType, DutyLaw

#: The motor constants, in the order of the loop Functions' actuator vectors.
CONSTANTS = ("K_t", "K_b", "R_a", "V_s")


def speed_function(spec, model) -> ca.Function:
    """``omega_m(x)``: the motor speeds of ``[actuator] speed`` (one per input; 0 for torque actuators)."""
    names = model.symbols.names()
    s = model.symbols
    x = ca.vertcat(s.q, s.q_dot)
    if spec.type is ActuatorType.TORQUE:
        return ca.Function("omega_m", [x], [ca.SX.zeros(model.m)], ["x"], ["omega"])
    exprs = []
    for inp in model.inputs:
        try:
            exprs.append(parse_expression(spec.speed[inp], names))
        except ExpressionError as err:
            raise DesignError(f"actuator.speed.{inp}: position {err.position}: {err.message}") from None
    return ca.Function("omega_m", [x], [ca.vertcat(*exprs)], ["x"], ["omega"])


def _round(v):
    """Round half away from zero (C's roundf), elementwise on CasADi or numpy values."""
    return ca.sign(v) * ca.floor(ca.fabs(v) + 0.5)


@dataclass(frozen=True)
class Actuator:
    """The actuator of one design (see module docstring); constants are numbers or CasADi symbols."""

    speed: ca.Function
    K_t: float
    K_b: float
    R_a: float
    V_s: float
    duty: DutyLaw = DutyLaw.MOTOR_INVERSE
    kind: ActuatorType = ActuatorType.DC_MOTOR
    limit: tuple = ()
    counts: int = 0
    dead_band: int = 0

    @classmethod
    def of(cls, design, p) -> "Actuator":
        """The design's actuator with the constants of ``[actuator]``, else of the parameters ``p``."""
        spec, model = design.actuator, design.model
        if spec.type is ActuatorType.TORQUE:
            limit = tuple(float(spec.limit[u]) for u in model.inputs)
            return cls(design.motor_speed, 1.0, 0.0, 1.0, 1.0, kind=spec.type, limit=limit)
        par = dict(zip(model.parameters, p))
        const = {k: getattr(spec, k) if getattr(spec, k) is not None else par.get(k) for k in CONSTANTS}
        missing = [k for k, v in const.items() if v is None]
        if missing:
            raise DesignError(f"actuator: needs {', '.join(missing)} (as model parameters or in [actuator])")
        K_t, K_b, R_a, V_s = (float(const[k]) for k in CONSTANTS)  # type: ignore[arg-type]
        counts = int(spec.counts or 0)
        return cls(design.motor_speed, K_t, K_b, R_a, V_s, spec.duty, spec.type, (), counts, int(spec.dead_band))

    @property
    def motors(self) -> bool:
        """DC motors (``dc-motor``, ``pwm``): a duty cycle and a back-emf between command and torque."""
        return self.kind is not ActuatorType.TORQUE

    def with_constants(self, c) -> "Actuator":
        """The actuator with its constants (K_t, K_b, R_a, V_s) replaced by the symbols ``c``."""
        if not self.motors:
            return self
        return replace(self, **{k: c[i] for i, k in enumerate(CONSTANTS)})

    def constants(self) -> np.ndarray:
        """(K_t, K_b, R_a, V_s)."""
        return np.array([float(getattr(self, k)) for k in CONSTANTS])

    def _duty(self, tau, omega):
        """D from the commanded torque, saturated at +-1 (eq 110-113)."""
        if self.duty is DutyLaw.SCALED_BACK_EMF:
            D = self.R_a / (self.K_t * self.V_s) * (tau + omega * self.K_b)
        else:
            D = (self.R_a * tau / self.K_t + self.K_b * omega) / self.V_s
        return ca.fmin(1.0, ca.fmax(-1.0, D))

    def command(self, tau, omega):
        """What the hardware takes: sat(tau) [N m], D in [-1, 1], or the PWM count n (an integer value)."""
        if self.kind is ActuatorType.TORQUE:
            lim = ca.DM(list(self.limit))
            return ca.fmin(lim, ca.fmax(-lim, tau))
        D = self._duty(tau, omega)
        if self.kind is ActuatorType.DC_MOTOR:
            return D
        n = _round(self.counts * D)
        return ca.if_else(ca.fabs(n) < self.dead_band, 0.0 * n, n) if self.dead_band else n

    def held(self, cmd):
        """What the plant holds from the hardware command: the torque, D, or n / counts."""
        return cmd / self.counts if self.kind is ActuatorType.PWM else cmd

    def duty_cycle(self, tau, omega):
        """The plant's held input from the law's torque: ``held(command(tau, omega))``."""
        return self.held(self.command(tau, omega))

    def torque(self, D, omega):
        """The plant's torque from the held input (the motor's at duty D; D itself for torque)."""
        if not self.motors:
            return D
        return self.K_t * (self.V_s * D - self.K_b * omega) / self.R_a

    def command_unit(self) -> str:
        """Unit of :meth:`command`: N m, 1 (a duty) or counts."""
        return {ActuatorType.TORQUE: "N m", ActuatorType.DC_MOTOR: "1", ActuatorType.PWM: "counts"}[self.kind]
