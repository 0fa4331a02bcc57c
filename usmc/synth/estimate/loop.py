"""The whole sampled loop from sensor readings to duty cycles as one CasADi Function.

``usmc_update(t, sensors, s, p) -> (duty, s_next, status, estimate)`` runs, once per sample dt:

1. the complementary filter of the lean (thesis eq 118, :mod:`~usmc.synth.estimate.lean`) on
   the gyro rate and the accelerometer's specific force;
2. one encoder observer per measured coordinate (thesis Appendix C,
   :mod:`~usmc.synth.estimate.encoder`) on y = offset + counts x one count; encoders fixed to
   the leaning body read coordinate - lean, so psi = y_hat + theta_hat and
   psi_dot = y_hat_dot + gyro;
3. dead reckoning of the eliminated coordinates and the heading
   (:mod:`~usmc.synth.estimate.reckon`);
4. the controller step (:func:`usmc.synth.law.controller.step_function`: navigation, law,
   controller state) at the estimated state;
5. the motor map, torque to duty with back-emf compensation at the estimated motor speed
   relative to the body, saturated at +-1 (thesis eq 110-113, :mod:`usmc.synth.design.actuator`);
   without ``[actuator]`` the "duty" is the torque.

``s`` is the caller-owned state (:attr:`UpdateLayout.state`): the lean estimate, each observer's
(angle, speed) and encoder offset, the previous coordinate estimates, the dead-reckoned
eliminated coordinates and the controller state.  status is the step's (0 ok, 1 singular, 2 not
finite, a non-finite sensor included); when it is not 0, duty = 0 and s_next = s (0 if s is not
finite), so every output stays finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.synth.design.actuator import Actuator
from usmc.synth.estimate.encoder import EncoderObserver
from usmc.synth.estimate.lean import complementary_filter
from usmc.synth.estimate.reckon import reckoning_function
from usmc.synth.law.controller import STATUS_NOT_FINITE, STATUS_OK, _all_finite, build_controller, step_function

UPDATE_NAME = "usmc_update"


@dataclass(frozen=True)
class Channel:
    """One entry of a vector of the update Function: its name, unit and what it holds."""

    name: str
    unit: str
    note: str


@dataclass(frozen=True)
class UpdateLayout:
    """What each entry of the update Function's vectors holds."""

    sensors: tuple
    state: tuple
    estimate: tuple
    duty: tuple
    s0: np.ndarray

    def index(self, vector: str, name: str) -> int:
        return [c.name for c in getattr(self, vector)].index(name)


@dataclass(frozen=True)
class Update:
    """The update Function of a synthesis (see module docstring), its layout and estimators."""

    function: ca.Function
    layout: UpdateLayout
    observer: EncoderObserver
    a: float
    dt: float


def _layout(syn, spec, ctrl, x0, qe0, p) -> UpdateLayout:
    model = syn.design.model
    coords = list(model.coordinates)
    n = model.n
    sensors = [Channel(f"enc:{c}", "counts", f"encoder of {c} since start (counts)") for c in spec.encoders]
    sensors += [
        Channel(f"gyro:{spec.lean}", "rad/s", f"rate gyro, d{spec.lean}/dt"),
        Channel("accel:x", "m/s^2", "specific force across the body, positive forward"),
        Channel("accel:z", "m/s^2", "specific force along the body, positive up (+g upright at rest)"),
    ]
    rel = spec.relative_to
    unit = {c: model.units.get(c, "rad") for c in coords}
    state = [Channel(f"est:{spec.lean}", unit[spec.lean], "lean estimate (eq 118)")]
    s0 = [x0[coords.index(spec.lean)]]
    for c in spec.encoders:
        i = coords.index(c)
        y0 = x0[i] - (x0[coords.index(rel)] if rel else 0.0)
        rate0 = x0[n + i] - (x0[n + coords.index(rel)] if rel else 0.0)
        what = f"{c} - {rel}" if rel else c
        state += [
            Channel(f"obs:{c}", unit[c], f"observer: encoder angle ({what})"),
            Channel(f"obs:{c}_dot", f"{unit[c]}/s", f"observer: encoder speed (d/dt of {what})"),
            Channel(f"offset:{c}", unit[c], f"encoder angle ({what}) at count 0"),
        ]
        s0 += [y0, rate0, y0]
    state += [Channel(f"prev:{c}", unit[c], f"{c} estimate of the last sample") for c in coords]
    s0 += list(x0[:n])
    state += [Channel(f"est:{c}", "m", f"dead-reckoned {c}") for c in model.eliminated]
    s0 += list(qe0)
    z0 = ctrl.initial_state(x0, p, syn.design.free_value)
    state += [Channel(f"ctrl:{z}", "", "controller state") for z in ctrl.z_names]
    s0 += list(z0)
    estimate = [Channel(name, unit.get(name, ""), "estimated state") for name in model.state]
    estimate += [Channel(c, "m", "dead-reckoned") for c in model.eliminated]
    estimate += [Channel("heading", "rad", "heading of the estimated coordinates")]
    act = syn.design.actuator
    kind = str(act.type) if act is not None else "torque"
    duty_unit, what = {
        "torque": ("N m", "torque"),
        "dc-motor": ("1", "duty cycle in [-1, 1]"),
        "pwm": ("counts", "PWM count"),
    }[kind]
    duty = [Channel(u, duty_unit, what) for u in model.inputs]
    return UpdateLayout(tuple(sensors), tuple(state), tuple(estimate), tuple(duty), np.array(s0, dtype=float))


def _motor_map(design, model, p):
    """The controller's motors with K_t, K_b, R_a, V_s from [actuator] or the parameters p (SX)."""
    if design.actuator is None:
        return None
    numeric = Actuator.of(design, model.p_vector())
    if not numeric.motors:
        return numeric
    consts = []
    for k in ("K_t", "K_b", "R_a", "V_s"):
        given = getattr(design.actuator, k)
        consts.append(ca.SX(given) if given is not None else p[model.parameters.index(k)])
    return numeric.with_constants(ca.vertcat(*consts))


def build_update(syn, dt: float, x0=None, qe0=None) -> Update:
    """The update Function of a synthesis at sample time dt (see module docstring).

    ``x0``, ``qe0`` (default: the design's initial state) set the layout's initial state s0.
    """
    design = syn.design
    spec = design.estimation
    if spec is None:
        raise DesignError(f"design {design.name!r} has no [estimation] table")
    ctrl = build_controller(syn)
    model = ctrl.law.model
    coords, n, ne = list(model.coordinates), model.n, len(model.eliminated)
    sim = design.simulation
    if x0 is None:
        x0 = np.array([sim.initial.get(s, 0.0) for s in model.state], dtype=float)
    if qe0 is None:
        qe0 = np.array([sim.initial.get(c, 0.0) for c in model.eliminated], dtype=float)
    p_num = np.asarray(syn.p, dtype=float)
    layout = _layout(syn, spec, ctrl, np.asarray(x0, float), np.asarray(qe0, float), p_num)
    obs = EncoderObserver.from_spec(spec, dt)
    a = spec.weight(dt)
    ns, nsens = len(layout.state), len(layout.sensors)
    t, sens, s, p = ca.SX.sym("t"), ca.SX.sym("sensors", nsens), ca.SX.sym("s", ns), ca.SX.sym("p", len(p_num))
    ne_enc = len(spec.encoders)
    gyro, fx, fz = sens[ne_enc], sens[ne_enc + 1], sens[ne_enc + 2]
    theta = complementary_filter(s[0], gyro, fx, fz, a, dt)
    q = [ca.SX(0)] * n
    qd = [ca.SX(0)] * n
    il = coords.index(spec.lean)
    q[il], qd[il] = theta, gyro
    s_next = [theta]
    for j, c in enumerate(spec.encoders):
        base = 1 + 3 * j
        offset = s[base + 2]
        xo = obs.step(s[base : base + 2], offset + sens[j] * obs.count)
        i = coords.index(c)
        q[i] = xo[0] + (theta if spec.relative_to else 0)
        qd[i] = xo[1] + (gyro if spec.relative_to else 0)
        s_next += [xo[0], xo[1], offset]
    k = 1 + 3 * ne_enc
    q_prev, qe_prev, z = s[k : k + n], s[k + n : k + n + ne], s[k + n + ne :]
    qv, qdv = ca.vertcat(*q), ca.vertcat(*qd)
    nav = design.navigation
    reck = reckoning_function(model, nav.heading if nav is not None else None)(q_prev=q_prev, q=qv, qe=qe_prev, p=p)
    x_hat = ca.vertcat(qv, qdv)
    step = step_function(syn, dt, controller=ctrl)(t=t, x=x_hat, qe=reck["qe_next"], z=z, p=p)
    u = step["u"]
    act = _motor_map(design, model, p)
    duty = act.command(u, act.speed(x_hat)) if act is not None else u  # what the hardware takes
    s_next_v = ca.vertcat(*s_next, qv, reck["qe_next"], step["z_next"])
    estimate = ca.vertcat(x_hat, reck["qe_next"], reck["heading"])
    status = ca.if_else(
        ca.logic_not(_all_finite(ca.vertcat(sens, s))),
        STATUS_NOT_FINITE,
        ca.if_else(
            step["status"] != STATUS_OK,
            step["status"],
            ca.if_else(ca.logic_not(_all_finite(ca.vertcat(duty, s_next_v))), STATUS_NOT_FINITE, STATUS_OK),
        ),
    )
    ok = status == STATUS_OK
    duty_safe = ca.if_else(ok, duty, ca.SX.zeros(duty.shape[0]))
    s_safe = ca.if_else(ok, s_next_v, ca.if_else(_all_finite(s), s, ca.SX.zeros(ns)))
    est_safe = ca.if_else(_all_finite(estimate), estimate, ca.SX.zeros(estimate.shape[0]))
    fn = ca.Function(
        UPDATE_NAME,
        [t, sens, s, p],
        [duty_safe, s_safe, status, est_safe],
        ["t", "sensors", "s", "p"],
        ["duty", "s_next", "status", "estimate"],
    )
    return Update(fn, layout, obs, a, float(dt))
