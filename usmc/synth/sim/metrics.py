"""Scalar figures of a run: errors, peaks, saturation, Lyapunov decrease, angle-path figures."""

from __future__ import annotations

import numpy as np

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
    """Scalar figures of a run (keys of docs/design-file.md, plus planar errors)."""
    n = model.n
    q = res.x[:, :n]
    err = q - res.desired
    out = {
        "max_abs": {c: float(np.max(np.abs(q[:, i]))) for i, c in enumerate(model.coordinates)},
        "rms_error": {
            c: float(np.sqrt(np.mean(err[:, i] ** 2))) for i, c in enumerate(model.coordinates) if c in design.tracked
        },
        "peak_input": {c: float(np.max(np.abs(res.u[:, j]))) for j, c in enumerate(model.inputs)},
        "t_end": float(res.t[-1]),
    }
    if res.duty.size:
        out["saturated_fraction"] = float(np.mean(np.any(np.abs(res.duty) >= 1.0 - 1e-12, axis=1)))
    if res.path.size:
        d = res.position_error()
        t0, t1 = window if window is not None else (0.0, float(res.t[-1]))
        sel = (res.t >= t0 - 1e-9) & (res.t <= t1 + 1e-9)
        out["mean_position_error"] = float(np.mean(d[sel])) if np.any(sel) else None
        out["max_position_error"] = float(np.max(d[sel])) if np.any(sel) else None
        out["window"] = [float(t0), float(t1)]
    V = res.V
    if np.all(np.isfinite(V)) and len(V) > 1:
        dV = np.diff(V)
        out["V_final"] = float(V[-1])
        out["V_decreasing_fraction"] = float(np.mean(dV <= 1e-9 * max(1.0, float(np.max(V)))))
    else:
        out["V_final"] = None
        out["V_decreasing_fraction"] = None
    if res.z.shape[1]:
        out["controller_state_final"] = {name: float(res.z[-1, j]) for j, name in enumerate(res.z_names)}
    return out
