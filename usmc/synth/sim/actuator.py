"""DC motors driven by a duty cycle (thesis eq 110-113): torque to duty and back."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from usmc.errors import DesignError, ExpressionError
from usmc.models.expr import parse_expression
from usmc.synth.design.spec import DutyLaw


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
    def from_table(cls, table, model, p_plant):
        if table.get("type", "dc-motor") != "dc-motor":
            raise DesignError("actuator.type: only 'dc-motor' is known")
        speeds = table.get("speed", {})
        if sorted(speeds) != sorted(model.inputs):
            raise DesignError(f"actuator.speed: needs one motor speed expression per input ({', '.join(model.inputs)})")
        names = model.symbols.names()
        exprs = []
        for inp in model.inputs:
            try:
                exprs.append(parse_expression(speeds[inp], names))
            except ExpressionError as err:
                raise DesignError(f"actuator.speed.{inp}: position {err.position}: {err.message}") from None
        s = model.symbols
        fn = ca.Function("omega_m", [ca.vertcat(s.q, s.q_dot)], [ca.vertcat(*exprs)])
        par = dict(zip(model.parameters, p_plant))
        const = {k: table.get(k, par.get(k)) for k in ("K_t", "K_b", "R_a", "V_s")}
        missing = [k for k, v in const.items() if v is None]
        if missing:
            raise DesignError(f"actuator: needs {', '.join(missing)} (as model parameters or in [actuator])")
        try:
            duty = DutyLaw(table.get("duty", "motor-inverse"))
        except ValueError:
            raise DesignError(f"actuator.duty: must be one of {', '.join(d.value for d in DutyLaw)}") from None
        return cls(fn, float(const["K_t"]), float(const["K_b"]), float(const["R_a"]), float(const["V_s"]), duty)

    def duty_cycle(self, tau, omega):
        """D from the commanded torque, saturated at +-1."""
        if self.duty is DutyLaw.SCALED_BACK_EMF:
            D = self.R_a / (self.K_t * self.V_s) * (tau + omega * self.K_b)
        else:
            D = (self.R_a * tau / self.K_t + self.K_b * omega) / self.V_s
        return ca.fmin(1.0, ca.fmax(-1.0, D))

    def torque(self, D, omega):
        return self.K_t * (self.V_s * D - self.K_b * omega) / self.R_a
