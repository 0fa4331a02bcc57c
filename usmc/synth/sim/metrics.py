"""Scalar figures of a run: errors, peaks, saturation, Lyapunov decrease, angle-path figures."""

from __future__ import annotations

import numpy as np

from usmc.synth.design.actuator import Actuator
from usmc.synth.design.spec import ActuatorType
from usmc.synth.sim.result import SimulationResult


def angle_path_metrics(res: SimulationResult, model, coordinate: str, amplitude: float, period: float) -> dict:
    """Table 14's figures for a sinusoidal angle path, over the whole periods after the first.

    ``phase_lag`` [s]: delay of the response's fundamental (least-squares fit of sin and cos
    at 2 pi / period) behind the desired one's; ``overshoot`` [rad]: mean over periods of
    max(q) - amplitude (0 if below); ``mean_angle_error`` [rad]: mean |q - q_d|.
    """
    i = model.coordinates.index(coordinate)
    q, qd, t = res.x[:, i], res.desired[:, i], res.t
    w = 2 * np.pi / period
    sel = t >= period - 1e-9
    if np.count_nonzero(sel) < 4:
        return {"phase_lag": None, "overshoot": None, "mean_angle_error": None}
    basis = np.c_[np.sin(w * t[sel]), np.cos(w * t[sel])]
    phase = lambda y: np.arctan2(*np.linalg.lstsq(basis, y, rcond=None)[0][::-1])
    lag = (phase(qd[sel]) - phase(q[sel])) / w
    lag = (lag + period / 2) % period - period / 2
    overs = []
    k = 1
    while (k + 1) * period <= t[-1] + 1e-9:
        per = (t >= k * period - 1e-9) & (t < (k + 1) * period - 1e-9)
        if np.any(per):
            overs.append(max(0.0, float(np.max(q[per])) - amplitude))
        k += 1
    return {
        "phase_lag": float(lag),
        "overshoot": float(np.mean(overs)) if overs else None,
        "mean_angle_error": float(np.mean(np.abs(q[sel] - qd[sel]))),
    }


def metrics(res: SimulationResult, model, design, window=None) -> dict:
    """Scalar figures of a run (keys of docs/design-file.md, plus planar errors).

    No figure that is zero by construction: with an enabled navigational loop the tracked
    coordinates' desired positions are their measured positions (thesis after eq 98), so their
    ``rms_error`` is left out; the free coordinates have no reference.  Navigation designs get
    ``position_error`` (planar distance to the path point at the same time: mean, max, rms over
    the window and the mean of each lap of the path's period 2 pi / omega) and
    ``heading_error`` (heading minus the path's heading, wrapped to (-pi, pi]), and, separately,
    ``inner_loop_error``: the tracked coordinates' rates against the navigation's commands.
    ``peak_input`` is compared with the input limits the design gives (a DC motor's stall
    torque K_t V_s / R_a); ``inputs_over_limit`` names the inputs whose peak exceeds them.
    """
    n = model.n
    q = res.x[:, :n]
    err = q - res.desired
    nav = design.navigation
    nav_owns = nav is not None and bool(_nav(nav, "enabled", True)) and res.path.size > 0
    out: dict = {"max_abs": {c: float(np.max(np.abs(q[:, i]))) for i, c in enumerate(model.coordinates)}}
    rms = {
        c: float(np.sqrt(np.mean(err[:, i] ** 2)))
        for i, c in enumerate(model.coordinates)
        if c in design.tracked and not nav_owns and np.any(err[:, i] != 0)
    }
    if rms:
        out["rms_error"] = rms
    if nav_owns and res.desired_rate.size:
        out["inner_loop_error"] = inner_loop_error(res, model, design)
    out.update(input_metrics(res, model, design))
    out["t_end"] = float(res.t[-1])
    if res.duty.size:
        act = getattr(design, "actuator", None)
        full: np.ndarray | float = 1.0  # duty 1, or the torque limit of a torque actuator
        if act is not None and str(getattr(act, "type", "dc-motor")) == "torque":
            full = np.array([act.limit[c] for c in model.inputs])
        out["saturated_fraction"] = float(np.mean(np.any(np.abs(res.duty) >= full * (1.0 - 1e-12), axis=1)))
    if res.path.size:
        out.update(planar_metrics(res, model, design, window))
    V = res.V
    if np.all(np.isfinite(V)) and len(V) > 1:
        dV = np.diff(V)
        out["V_final"] = float(V[-1])
        out["V_decreasing_fraction"] = float(np.mean(dV <= 1e-9 * max(1.0, float(np.max(V)))))
    else:
        out["V_final"] = None
        out["V_decreasing_fraction"] = None
        out["V_reason"] = "no Lyapunov function for this controller" if not np.any(np.isfinite(V)) else "not finite"
    if res.z.shape[1]:
        out["controller_state_final"] = {name: float(res.z[-1, j]) for j, name in enumerate(res.z_names)}
    return out


def inner_loop_error(res: SimulationResult, model, design) -> dict:
    """rms and max of q_dot - q_dot_cmd per tracked coordinate: how well the inner law follows the
    rates the navigational loop commands (eq 88, 92), apart from how well the path is followed."""
    out = {}
    for c in design.tracked:
        i = model.coordinates.index(c)
        e = res.x[:, model.n + i] - res.desired_rate[:, i]
        out[f"{c}_dot"] = {"rms": float(np.sqrt(np.mean(e**2))), "max": float(np.max(np.abs(e)))}
    return out


def input_limits(model, design) -> dict:
    """{input: limit}: the model's ``[inputs] limits``, replaced by a torque actuator's limit or
    by DC motors' stall torque K_t V_s / R_a (thesis eq 110-113, the plant's constants)."""
    limits = dict(getattr(model, "input_limits", None) or {})
    if getattr(design, "actuator", None) is None:
        return limits
    act = Actuator.of(design, model.p_vector())
    stall = act.limit if act.kind is ActuatorType.TORQUE else [act.K_t * act.V_s / act.R_a] * len(model.inputs)
    limits.update(zip(model.inputs, map(float, stall)))
    return limits


def input_metrics(res: SimulationResult, model, design) -> dict:
    """``peak_input`` with the time of each peak, and the limits it exceeds."""
    peaks, when = {}, {}
    for j, c in enumerate(model.inputs):
        k = int(np.argmax(np.abs(res.u[:, j])))
        peaks[c], when[c] = float(res.u[k, j]), float(res.t[k])
    out: dict = {"peak_input": {c: abs(v) for c, v in peaks.items()}, "peak_input_time": when}
    limits = input_limits(model, design)
    if limits:
        out["input_limits"] = limits
        over = {c: peaks[c] for c in peaks if c in limits and abs(peaks[c]) > limits[c]}
        if over:
            out["inputs_over_limit"] = {
                c: f"{v:.4g} at t = {when[c]:.3g} s exceeds the limit {limits[c]:.4g}" for c, v in over.items()
            }
    return out


def planar_metrics(res: SimulationResult, model, design, window=None) -> dict:
    """Position error to the path point at the same time (window and per lap), heading error."""
    d = res.position_error()
    t = res.t
    t0, t1 = window if window is not None else (0.0, float(t[-1]))
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    out: dict = {"window": [float(t0), float(t1)]}
    if not np.any(sel):
        out["position_error"] = None
        out["position_error_reason"] = "no sample in the window"
        return out
    ds = d[sel]
    pos: dict = {"mean": float(np.mean(ds)), "max": float(np.max(ds)), "rms": float(np.sqrt(np.mean(ds**2)))}
    omega = _nav(design.navigation, "omega", None)
    laps = []
    if omega:
        period = 2 * np.pi / abs(float(omega))
        k = 0
        dt = _median(np.diff(t)) if len(t) > 1 else 0.0
        while (k + 1) * period <= t[-1] + dt:
            lap = (t >= k * period - 1e-9) & (t <= (k + 1) * period + 1e-9)
            laps.append(float(np.mean(d[lap])))
            k += 1
        pos["period"] = float(period)
    pos["laps"] = laps
    out["position_error"] = pos
    out["mean_position_error"] = pos["mean"]
    out["max_position_error"] = pos["max"]
    heading = _heading_error(res, model, design)
    if heading is not None:
        h = np.abs(heading[sel])
        rms = float(np.sqrt(np.mean(h**2)))
        out["heading_error"] = {"mean": float(np.mean(h)), "max": float(np.max(h)), "rms": rms}
    return out


def _heading_error(res: SimulationResult, model, design):
    """Heading h(q) minus the path's heading (the controller state nav:phi_d), wrapped; None without them."""
    if "nav:phi_d" not in res.z_names or not design.navigation:
        return None
    import casadi as ca

    name = _nav(design.navigation, "heading", "phi")
    s = model.symbols
    if name not in s:
        return None
    f = ca.Function("h", [s.q, s.p], [s[name]])
    p = model.p_vector()
    h = np.array(f(res.x[:, : model.n].T, p)).ravel()  # one call over all columns, not one per sample
    phid = res.z[:, res.z_names.index("nav:phi_d")]
    return (h - phid + np.pi) % (2 * np.pi) - np.pi


def _nav(nav, key: str, default):
    """A navigation setting from a NavigationSpec or its table."""
    if nav is None:
        return default
    if isinstance(nav, dict):
        return nav.get(key, default)
    return getattr(nav, key, default)


def _median(values: np.ndarray) -> float:
    """The median (as ``np.median``, whose NaN check imports ``numpy.ma``: 25 ms of every run)."""
    v = np.sort(np.asarray(values, dtype=float).ravel())
    k = len(v) // 2
    return float(v[k]) if len(v) % 2 else float((v[k - 1] + v[k]) / 2)
