"""LQR targets of the gain match: continuous (thesis eq 120-121) and sampled at a rate.

Continuous (the thesis's design, eq 120-121)::

    K = lqr(A, B, Q, R),  u = -K x,

with Bryson's rule Q = diag(1 / x_max^2), R = diag(1 / u_max^2) when the limits are given.

Sampled at ``rate`` Hz with a zero-order hold (the loop the controller runs): the exact ZOH
discretisation of the linearisation, T = 1 / rate,

    Phi = e^{A T},  Gamma = int_0^T e^{A s} ds B,  x_{k+1} = Phi x_k + Gamma u_k,

and K of the discrete LQR (python-control ``dlqr``: min sum x_k^T Q x_k + u_k^T R u_k, Q and R
the continuous weights read as per-sample weights).

One-sample computation delay (``delay = 1``: u_k is computed from x_k and applied at k + 1).
The state is augmented with the input being applied, xi_k = [x_k; u_{k-1}]::

    xi_{k+1} = [[Phi, Gamma], [0, 0]] xi_k + [0; I] u_k,   u_k = -[K_x, K_u] xi_k,

with weights blkdiag(Q, 0) and R.  The USMC law is a static function of the measured state,
so only K_x can be matched; K_u (feedback of the previous input) has no counterpart in the law
and is dropped.  The loop that actually runs is then xi_{k+1} = [[Phi, Gamma], [-K_x, 0]] xi_k,
whose spectral radius is what the match checks and constrains (:mod:`usmc.synth.gains.match`);
the dropped K_u is reported so that the user sees how far the implementable law is from the
optimal delayed one.

DC motors driven by a duty cycle (thesis eq 110-113): the controller turns its torque command
into D = (R_a tau / K_t + K_b omega_m) / V_s and the motor gives tau = K_t (V_s D - K_b
omega_m) / R_a, omega_m the motor's speed relative to the body (psi_dot - theta_dot for the
Segbot).  Write g = K_t V_s / R_a (stall torque at full duty), c = K_t K_b / R_a and
omega_m = Omega x near the operating point.  The held quantity is the duty, so the sampled
plant's input is v = g D = tau_cmd + c Omega x_k and, between samples,

    x_dot = (A - B c Omega) x + B v.

In continuous time the back-emf compensation cancels exactly: v = -(K - c Omega) x gives
A - B K.  Sampled it does not: the back-emf term acts on the current speed while the
compensation used the speed at the sample (the motor adds damping inside the period).  So a
sampled design with motors discretises (A - B c Omega, B), designs K_v for the input v (R weighs
v, whose limit is the stall torque g: |D| <= 1), and matches the law's torque gain
K = K_v + c Omega.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usmc.synth.gains.stability import ControllerLinearization, sampled_closed_loop, zoh


def bryson_weights(bryson) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's rule (thesis eq 120): Q = diag(1 / x_max^2), R = diag(1 / u_max^2)."""
    Q = np.diag(1.0 / np.asarray(bryson["x_max"], float) ** 2)
    R = np.diag(1.0 / np.asarray(bryson["u_max"], float) ** 2)
    return Q, R


def _weights(Q, R, bryson):
    if bryson is not None:
        return bryson_weights(bryson)
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    return (np.diag(Q) if Q.ndim == 1 else Q), (np.diag(R) if R.ndim == 1 else R)


def lqr_target(A, B, Q=None, R=None, bryson=None) -> np.ndarray:
    """K of python-control's continuous LQR (u = -K x); Bryson's rule if ``bryson`` is given."""
    import control

    if bryson is not None:
        Q, R = bryson_weights(bryson)
    K, _, _ = control.lqr(A, B, Q, R)
    return np.asarray(K, float)


@dataclass(frozen=True)
class MotorLoop:
    """The duty-cycle motors of a design, linearised at the operating point (module docstring).

    Attributes
    ----------
    g : (m,) array
        Stall torque per unit duty, K_t V_s / R_a [N m].
    c : (m,) array
        Back-emf torque per unit motor speed, K_t K_b / R_a [N m s/rad].
    Omega : (m, 2n) array
        d omega_m / dx at the operating point.
    """

    g: np.ndarray
    c: np.ndarray
    Omega: np.ndarray

    def plant(self, A, B) -> tuple[np.ndarray, np.ndarray]:
        """(A - B c Omega, B): the plant seen by the held input v = g D."""
        return np.asarray(A) - np.asarray(B) @ (self.c[:, None] * self.Omega), np.asarray(B)

    def v_gain(self, K) -> np.ndarray:
        """K_v = K - c Omega: the feedback of v = tau_cmd + c omega_m implied by the torque gain K."""
        return np.asarray(K) - self.c[:, None] * self.Omega

    def torque_gain(self, K_v) -> np.ndarray:
        """K = K_v + c Omega: the law's torque gain that realises the feedback K_v of v."""
        return np.asarray(K_v) + self.c[:, None] * self.Omega


def motor_loop(design, x0) -> MotorLoop | None:
    """The design's ``[actuator]`` linearised at x0: DC motors (``dc-motor``, ``pwm``), else None.

    A torque actuator's saturation is the identity inside its limits, and a PWM count's
    rounding and dead band are a bounded error of at most max(1/2, dead_band) / counts in duty
    about the DC motor's map: the linear loop is the DC motor's (docs/export.md).
    """
    table = getattr(design, "actuator", None)
    if not table or not table.motors:
        return None
    import casadi as ca

    from usmc.synth.design.actuator import Actuator

    model = design.model
    act = Actuator.of(design, model.p_vector())
    x = ca.SX.sym("x", 2 * model.n)
    Omega = np.array(ca.Function("dOmega", [x], [ca.jacobian(act.speed(x), x)])(np.asarray(x0, float)))
    m = model.m
    return MotorLoop(g=np.full(m, act.K_t * act.V_s / act.R_a), c=np.full(m, act.K_t * act.K_b / act.R_a), Omega=Omega)


@dataclass(frozen=True)
class SampledTarget:
    """The discrete LQR target at a rate (module docstring).

    Attributes
    ----------
    K : (m, 2n) array
        Target of the law's torque gain (u = -K x), K_x mapped through the motors if any.
    K_u : (m, m) array or None
        The dropped feedback of the previous input (``delay = 1``), in the held input's units.
    rate : float [Hz]
    delay : int
    Phi, Gamma : arrays
        ZOH model of the held input (with the motors' back-emf if any).
    eigenvalues : array
        Closed-loop eigenvalues of the optimal discrete loop (with K_u when delayed).
    """

    K: np.ndarray
    K_u: np.ndarray | None
    rate: float
    delay: int
    Phi: np.ndarray
    Gamma: np.ndarray
    eigenvalues: np.ndarray


def discrete_lqr_target(A, B, Q=None, R=None, bryson=None, *, rate, delay=0, motor=None) -> SampledTarget:
    """K of the discrete LQR of the ZOH model at ``rate`` Hz (module docstring)."""
    import control

    Q, R = _weights(Q, R, bryson)
    Ah, Bh = motor.plant(A, B) if motor is not None else (np.asarray(A, float), np.asarray(B, float))
    Phi, Gam = zoh(Ah, Bh, 1.0 / float(rate))
    n, m = Gam.shape
    K_u = None
    if delay:
        Pa = np.block([[Phi, Gam], [np.zeros((m, n + m))]])
        Ga = np.r_[np.zeros((n, m)), np.eye(m)]
        Qa = np.zeros((n + m, n + m))
        Qa[:n, :n] = Q
        Ka, _, E = control.dlqr(Pa, Ga, Qa, R)
        Ka = np.asarray(Ka, float)
        Kx, K_u = Ka[:, :n], Ka[:, n:]
    else:
        Kx, _, E = control.dlqr(Phi, Gam, Q, R)
        Kx = np.asarray(Kx, float)
    K = motor.torque_gain(Kx) if motor is not None else Kx
    return SampledTarget(K, K_u, float(rate), int(delay), Phi, Gam, np.asarray(E))


def sampled_loop_matrix(A, B, K, rate, delay=0, motor=None) -> np.ndarray:
    """The sampled closed loop that runs with the law's torque gain K (no controller state).

    Without delay x_{k+1} = (Phi - Gamma K_v) x_k; with ``delay = 1`` the state is
    [x_k; u_{k-1}] and the matrix is [[Phi, Gamma], [-K_v, 0]].  K_v = K - c Omega with
    motors, K otherwise (:func:`usmc.synth.gains.stability.sampled_closed_loop`).
    """
    return sampled_closed_loop(A, B, ControllerLinearization.static(K), 1.0 / float(rate), delay, motor)


def loop_states(A, K, state, columns, tol: float = 0.0) -> list[int]:
    """Indices of the states whose modes the inner loop owns.

    A state outside the matched ``columns`` whose column is zero in both A and K (a tracked
    position that the navigational loop sets, psi_d = psi) is a pure integrator of the others:
    it adds an eigenvalue 0 (1 when sampled) that the outer loop, not the law, places.  The
    loop is block triangular, and its other eigenvalues are those of the remaining states.
    """
    A, K = np.asarray(A, float), np.asarray(K, float)
    keep = []
    for j, name in enumerate(state):
        passive = name not in columns and np.all(np.abs(A[:, j]) <= tol) and np.all(np.abs(K[:, j]) <= tol)
        if not passive:
            keep.append(j)
    return keep


def sampled_spectral_radius(A, B, K, rate, delay=0, motor=None, keep=None) -> float:
    """max |eig| of :func:`sampled_loop_matrix` on the states ``keep`` (all if None)."""
    A, B, K = np.asarray(A, float), np.asarray(B, float), np.asarray(K, float)
    if keep is not None:
        A, B, K = A[np.ix_(keep, keep)], B[keep], K[:, keep]
        if motor is not None:
            motor = MotorLoop(motor.g, motor.c, motor.Omega[:, keep])
    return float(np.max(np.abs(np.linalg.eigvals(sampled_loop_matrix(A, B, K, rate, delay, motor)))))
