"""The exported step with the actuator map: ``u`` is what the hardware takes.

``usmc_step(t, x, qe, z, p) -> (u, z_next, status)`` of :func:`usmc.synth.law.controller.step_function`
outputs the law's torque.  :func:`hardware_step` composes it with the design's ``[actuator]``
(:meth:`usmc.synth.design.actuator.Actuator.command`): a saturated torque [N m], a duty cycle in
[-1, 1], or a signed PWM count.  The motor constants K_t, K_b, R_a, V_s come from ``[actuator]``
where it gives them, else from the parameter vector p the step receives (as the simulation's
controller does).  A status other than 0 commands 0 (no torque, duty 0, count 0): the safe
output, where a DC motor's back-emf term would otherwise command a duty.
"""

from __future__ import annotations

import casadi as ca

from usmc.synth.design.actuator import CONSTANTS, Actuator


def controller_actuator(design, p) -> Actuator | None:
    """The controller's actuator with its constants as the SX entries of ``p`` (or the given numbers)."""
    spec = getattr(design, "actuator", None)
    if spec is None:
        return None
    model = design.model
    numeric = Actuator.of(design, model.p_vector())
    if not numeric.motors:
        return numeric
    consts = []
    for k in CONSTANTS:
        given = getattr(spec, k)
        consts.append(ca.SX(given) if given is not None else p[model.parameters.index(k)])
    return numeric.with_constants(ca.vertcat(*consts))


def hardware_step(design, step: ca.Function) -> ca.Function:
    """``step`` with ``u`` mapped through the design's actuator (module docstring); unchanged without one."""
    if getattr(design, "actuator", None) is None:
        return step
    names = step.name_in()
    args = [ca.SX.sym(nm, step.size1_in(i)) for i, nm in enumerate(names)]
    out = step.call(dict(zip(names, args)))
    x, p = args[names.index("x")], args[names.index("p")]
    act = controller_actuator(design, p)
    assert act is not None
    cmd = act.command(out["u"], act.speed(x))
    safe = ca.if_else(out["status"] == 0, cmd, ca.SX.zeros(cmd.shape))
    return ca.Function(step.name(), args, [safe, out["z_next"], out["status"]], names, ["u", "z_next", "status"])
