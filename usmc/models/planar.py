"""The planar motion of a model with eliminated X, Y along a trajectory: the path its desired
coordinates trace, its heading and the heading of a path (the report's path and heading errors).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

#: Speed along the desired path [m/s] below which its tangent (the desired heading) is held.
HEADING_MIN_SPEED = 1e-6


def reference_path(model, t: np.ndarray, qd: np.ndarray, qe0: np.ndarray) -> np.ndarray:
    """The planar path (N, 2) the desired coordinates trace: qe_dot(q_d, q_d_dot) of the rolling
    constraints integrated by the trapezoid rule from ``qe0``, q_d_dot by finite differences;
    (N, 0) when the model has no eliminated X, Y."""
    if len(t) < 2 or not {"X", "Y"} <= set(model.eliminated):
        return np.zeros((len(t), 0))
    vd = np.gradient(qd, t, axis=0)
    rates = model.dynamics.functions["qe_dot"].map(len(t))
    r = np.array(rates(qd.T, vd.T, np.tile(model.p_vector()[:, None], (1, len(t))))).T
    steps = 0.5 * (r[1:] + r[:-1]) * np.diff(t)[:, None]
    path = np.vstack([qe0, qe0 + np.cumsum(steps, axis=0)])
    return path[:, [model.eliminated.index("X"), model.eliminated.index("Y")]]


def heading(model, q: np.ndarray) -> np.ndarray:
    """The heading phi along q(t) (N, n): a coordinate, or the model's holonomic definition of
    phi; empty when the model has neither."""
    if "phi" in model.coordinates:
        return q[:, model.coordinates.index("phi")]
    ex = model.symbols.definitions.get("phi")
    if ex is None or ca.depends_on(ex, ca.vertcat(model.symbols.q_dot, model.symbols.u)):
        return np.zeros(0)
    fn = ca.Function("phi", [model.symbols.q, model.symbols.p], [ex]).map(len(q))
    return np.array(fn(q.T, np.tile(model.p_vector()[:, None], (1, len(q))))).ravel()


def path_heading(t: np.ndarray, path: np.ndarray) -> np.ndarray:
    """The direction of a path's tangent, atan2(dY, dX), held where the path stops (speed at
    most :data:`HEADING_MIN_SPEED`; before it first moves, its first moving direction)."""
    if path.size == 0 or len(t) < 2:
        return np.zeros(0)
    v = np.gradient(path, t, axis=0)
    moving = np.hypot(v[:, 0], v[:, 1]) > HEADING_MIN_SPEED
    if not moving.any():
        return np.zeros(len(t))
    idx = np.maximum.accumulate(np.where(moving, np.arange(len(t)), 0))
    idx[: int(np.argmax(moving))] = int(np.argmax(moving))
    return np.arctan2(v[:, 1], v[:, 0])[idx]
