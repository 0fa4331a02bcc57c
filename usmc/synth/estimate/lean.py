"""The complementary filter of a lean angle from a rate gyro and an accelerometer (thesis eq 118).

    theta_k = a (theta_{k-1} + g_k dt) + (1 - a) theta_accel,k,    a = tau / (tau + dt),

with g the gyro's rate and theta_accel = atan2(-f_x, f_z) the lean the accelerometer's specific
force (f_x across the body, positive forward; f_z along the body, positive up: +g when upright at
rest) points to.  As a first-order filter, a constant lean with a gyro bias b leaves the error

    e_k = a^k (e_0 - b tau') + b tau',    tau' = a dt / (1 - a)  (= tau exactly),

which decays with the time constant -dt / ln(a) (about tau for dt << tau).
"""

from __future__ import annotations

import math

import casadi as ca


def accel_angle(fx, fz):
    """The lean the specific force (f_x, f_z) in body axes points to: atan2(-f_x, f_z)."""
    return ca.atan2(-fx, fz)


def complementary_filter(theta, gyro, fx, fz, a: float, dt: float):
    """One step of eq 118 as an SX expression (see module docstring)."""
    return a * (theta + gyro * dt) + (1.0 - a) * accel_angle(fx, fz)


def filter_function(a: float, dt: float) -> ca.Function:
    """``lean(theta, gyro, fx, fz) -> theta_next`` (eq 118)."""
    theta, gyro, fx, fz = (ca.SX.sym(n) for n in ("theta", "gyro", "fx", "fz"))
    out = complementary_filter(theta, gyro, fx, fz, a, dt)
    return ca.Function("lean", [theta, gyro, fx, fz], [out], ["theta", "gyro", "fx", "fz"], ["theta_next"])


def time_constant(a: float, dt: float) -> float:
    """The filter's time constant -dt / ln(a) [s]."""
    return -dt / math.log(a)


def bias_error(a: float, dt: float, bias: float) -> float:
    """Steady-state lean error from a constant gyro bias: a dt b / (1 - a)."""
    return a * dt * bias / (1.0 - a)
