"""Simulated sensors and the sampled loop closed through them and the exported ``usmc_update``.

The sensors of ``[estimation]`` (thesis chapter 5), read at each sample from the plant's true
state x and acceleration q_ddot (seeded, :class:`SensorModel`):

* encoders: floor((y - y_0) / q) counts, y the encoder's angle (coordinate - lean when the
  motors turn with the body), q one count, 2 pi / (counts per revolution x gear ratio);
* rate gyro: the lean's rate plus a constant bias and white noise;
* accelerometer at ``height`` h along the body from the pivot, whose travel is ``forward``
  (an expression s_f(q)): the specific force in body axes, with the body's own acceleration,

      a_f = s_f_ddot + h (theta_ddot cos theta - theta_dot^2 sin theta),
      a_u = -h (theta_ddot sin theta + theta_dot^2 cos theta),
      f_x = a_f cos theta - (a_u + g) sin theta,   f_z = a_f sin theta + (a_u + g) cos theta,

  plus white noise on each axis (turning adds a lateral force, on an axis not read).

:func:`simulate_sensors` closes the loop: sensors from the plant, the update Function (or any
callable with its signature, e.g. the generated C through a pipe, examples/loop/) to the held
duty, the plant integrated over the sample by CVODES as :func:`usmc.synth.sim.runner.simulate`
does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from usmc.errors import DesignError
from usmc.models.expr import parse_expression
from usmc.synth.design.estimation import EstimationSpec
from usmc.synth.sim.result import SimulationResult

#: The gravity used when the model has no parameter ``g`` [m/s^2].
G_DEFAULT = 9.81


@dataclass(frozen=True)
class SensorModel:
    """The true sensor values of a design's ``[estimation]`` and their seeded imperfections."""

    spec: EstimationSpec
    function: ca.Function = field(repr=False)
    y0: np.ndarray

    @classmethod
    def build(cls, design, x0) -> "SensorModel":
        """From a design with ``[estimation]`` and the initial state x0 (the encoders' zero)."""
        spec = design.estimation
        if spec is None:
            raise DesignError(f"design {design.name!r} has no [estimation] table")
        model = design.model
        s = model.symbols
        q, qd, p = s.q, s.q_dot, s.p
        qdd = ca.SX.sym("q_ddot", model.n)
        coords = list(model.coordinates)
        il = coords.index(spec.lean)
        th, thd, thdd = q[il], qd[il], qdd[il]
        enc = [q[coords.index(c)] - (th if spec.relative_to else 0) for c in spec.encoders]
        g = p[model.parameters.index("g")] if "g" in model.parameters else ca.SX(G_DEFAULT)
        if spec.forward is not None:
            sf = parse_expression(spec.forward, s.names())
            v = ca.jtimes(sf, q, qd)
            acc = ca.jtimes(v, q, qd) + ca.jtimes(v, qd, qdd)
        else:
            acc = ca.SX(0)
        h = spec.height
        a_f = acc + h * (thdd * ca.cos(th) - thd**2 * ca.sin(th))
        a_u = -h * (thdd * ca.sin(th) + thd**2 * ca.cos(th))
        fx = a_f * ca.cos(th) - (a_u + g) * ca.sin(th)
        fz = a_f * ca.sin(th) + (a_u + g) * ca.cos(th)
        fn = ca.Function(
            "sensors",
            [ca.vertcat(q, qd), qdd, p],
            [ca.vertcat(*enc), thd, ca.vertcat(fx, fz)],
            ["x", "q_ddot", "p"],
            ["encoder", "gyro", "accel"],
        )
        y0 = np.array(fn(x=x0, q_ddot=np.zeros(model.n), p=model.p_vector())["encoder"]).ravel()
        return cls(spec, fn, y0)

    def true_values(self, x, q_ddot, p) -> dict:
        out = self.function(x=x, q_ddot=q_ddot, p=p)
        return {k: np.array(v).ravel() for k, v in out.items()}

    def read(self, x, q_ddot, p, rng: np.random.Generator) -> np.ndarray:
        """One sensor vector (counts, gyro [rad/s], f_x, f_z [m/s^2]) with quantisation and noise."""
        tv = self.true_values(x, q_ddot, p)
        noise = self.spec.noise
        counts = np.floor((tv["encoder"] - self.y0) / self.spec.count)
        gyro = tv["gyro"][0] + noise.gyro_bias + noise.gyro * rng.standard_normal()
        accel = tv["accel"] + noise.accel * rng.standard_normal(2)
        return np.r_[counts, gyro, accel]


#: ``update(t, sensors, s) -> (duty, s_next, status, estimate)``, numbers in and out.
UpdateCall = Callable[[float, np.ndarray, np.ndarray], tuple]


@dataclass(frozen=True)
class SensorRun:
    """A run closed through sensors: the result, the estimates and what estimation cost.

    ``estimation`` holds the lean error (rms, max) [rad], each encoder speed's error against the
    true speed (max) [rad/s], and the dead-reckoning drift |(X, Y)_est - (X, Y)| (final, max) [m].
    """

    result: SimulationResult
    estimate: np.ndarray
    sensors: np.ndarray
    estimation: dict


def function_call(update, p) -> UpdateCall:
    """An :data:`UpdateCall` of a CasADi update Function at controller parameters p."""

    def call(t, sensors, s):
        out = update(t=t, sensors=sensors, s=s, p=p)
        return (
            np.array(out["duty"]).ravel(),
            np.array(out["s_next"]).ravel(),
            int(out["status"]),
            np.array(out["estimate"]).ravel(),
        )

    return call


def simulate_sensors(design, synthesis=None, t_end: float | None = None, update: UpdateCall | None = None, **opts):
    """Close a design's sampled loop through its sensors and usmc_update (module docstring).

    Parameters
    ----------
    design : Design with ``[estimation]`` and a rate (``[simulation] rate`` or ``rate=``)
    synthesis : Synthesis, optional
    t_end : float, optional
    update : UpdateCall, optional
        The controller; default the update Function of the synthesis.
    **opts
        ``rate``, ``initial``, ``window``, ``seed`` (the sensors' seed) as
        :func:`usmc.synth.sim.runner.simulate`.

    Returns
    -------
    SensorRun
    """
    from usmc.models.integrator import cvodes
    from usmc.synth.estimate.loop import build_update
    from usmc.synth.sim.runner import _dae, _p, held_sample
    from usmc.synth.sim.setup import finish, prepare

    seed = opts.pop("seed", None)
    setup = prepare(design, "usmc", t_end=t_end, synthesis=synthesis, **opts)
    if setup.rate is None:
        raise DesignError(f"design {design.name!r}: a run through sensors needs a sample rate (expected a rate)")
    model, n = setup.model, setup.model.n
    ne = len(model.eliminated)
    upd = build_update(setup.syn, setup.dt, x0=setup.x0, qe0=setup.qe0)
    call = update or function_call(upd.function, setup.p_ctrl)
    sm = SensorModel.build(design, setup.x0)
    rng = np.random.default_rng(design.estimation.noise.seed if seed is None else seed)
    F = cvodes("zoh", _dae(setup), [setup.dt])
    f = model.dynamics.functions["f"]
    act = setup.act_plant
    s = upd.layout.s0.copy()
    nz = len(setup.ctrl.z_names)
    state = setup.w0()
    duty = np.zeros(model.m)
    grid = setup.time_grid()
    ws, holds, ests, reads = [state], [], [], []
    verdict, t_div, reason = "ok", None, ""
    for k, t_now in enumerate(grid[:-1]):
        x = state[: 2 * n]
        tau = np.array(act.torque(act.held(duty), act.speed(x))).ravel() if act is not None else duty
        qdd = np.array(f(x, tau, setup.p_plant)).ravel()[n:]
        sensors = sm.read(x, qdd, setup.p_plant, rng)
        duty, s, status, est = call(float(t_now), sensors, s)
        reads.append(sensors)
        ests.append(est)
        if status != 0:
            verdict, t_div, reason = "diverged", float(t_now), f"controller status {status}"
            break
        new, end = held_sample(setup, F, state, _p(setup, t_now, duty), t_now, grid[k + 1])
        if new is not None:
            new[2 * n + ne :] = s[len(s) - nz :]
            holds.append(duty)
            ws.append(new)
            state = new
        if end:
            verdict, (t_div, reason) = "diverged", end
            break
    holds.append(holds[-1] if holds else np.zeros(model.m))
    W = np.array(ws)
    result = finish(setup, grid[: len(W)], W, np.array(holds), verdict, t_div, reason)
    E = np.array(ests)
    return SensorRun(result, E, np.array(reads), _estimation_metrics(design, W[: len(E)], E, n, ne))


def _estimation_metrics(design, W, E, n, ne) -> dict:
    """Lean error, encoder speed errors and dead-reckoning drift (see :class:`SensorRun`)."""
    spec = design.estimation
    coords = list(design.model.coordinates)
    il = coords.index(spec.lean)
    lean_err = E[:, il] - W[:, il]
    out: dict = {
        "lean_error": {"rms": float(np.sqrt(np.mean(lean_err**2))), "max": float(np.max(np.abs(lean_err)))},
        "speed_error_max": {
            c: float(np.max(np.abs(E[:, n + coords.index(c)] - W[:, n + coords.index(c)]))) for c in spec.encoders
        },
    }
    if ne:
        drift = np.linalg.norm(E[:, 2 * n : 2 * n + ne] - W[:, 2 * n : 2 * n + ne], axis=1)
        out["drift"] = {"final": float(drift[-1]), "max": float(np.max(drift))}
    return out
