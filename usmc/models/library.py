"""Built-in models: the thesis's systems and two classics, each declared from its Lagrangian.

Every function returns a freshly derived :class:`~usmc.models.model.Model`; use
:func:`usmc.models.get_model` for the cached registry.  Docstrings give the energies and the
thesis equations they reproduce; discrepancies with printed equations are recorded in
``tests/test_library.py``.
"""

from __future__ import annotations

from typing import Callable

import casadi as ca

from usmc.models.model import Model, Symbols
from usmc.models.signature import ModelSignature

_G = 9.81


def _velocity(r: ca.SX, coords: ca.SX, rates: ca.SX) -> ca.SX:
    """Time derivative of a position vector along the given coordinate rates."""
    return ca.jtimes(r, coords, rates)


def cart_pole() -> Model:
    r"""Inverted pendulum on a cart (thesis eq 44, Table 1).

    T = 1/2 Mm x_dot^2 - 1/2 m_p l cos(theta) x_dot theta_dot + 1/2 J theta_dot^2,
    V = 1/2 m_p g l cos(theta),  B = [1, 0]^T (force F on the cart).

    Mm is the effective mass of cart, pendulum and wheels; J the pendulum's inertia about its
    base; theta = 0 is upright.  C is the Christoffel choice, C = [[0, 1/2 m_p l sin(theta)
    theta_dot], [0, 0]]; the printed eq 44 has cos(theta) in C12, a typo (eq 45 uses sin).
    """
    s = _cart_pole_symbols()
    xd, th, thd = s["x_dot"], s["theta"], s["theta_dot"]
    Mm, mp, l, J, g = (s[k] for k in ("Mm", "m_p", "l", "J", "g"))
    T = 0.5 * Mm * xd**2 - 0.5 * mp * l * ca.cos(th) * xd * thd + 0.5 * J * thd**2
    V = 0.5 * mp * g * l * ca.cos(th)
    return Model.declare(
        "cart-pole",
        s,
        T,
        V,
        [[1], [0]],
        units=dict(Mm="kg", m_p="kg", l="m", J="kg m^2", g="m/s^2"),
        description="inverted pendulum on a cart, force on the cart",
        reference="thesis eq 44, Table 1",
        positive=_POSITIVE["cart-pole"],
    )


def _cart_pole_symbols() -> Symbols:
    return Symbols(["x", "theta"], dict(Mm=5.0, m_p=1.0, l=0.7, J=0.2, g=_G), ["F"])


def segbot_holonomic() -> Model:
    r"""Segbot driven straight (both wheels together; thesis eq 54-59, Table 4).

    T = 3/2 m_w R^2 psi_dot^2 + 1/2 m_p ((R psi_dot + h_c cos(theta) theta_dot)^2
        + (h_c sin(theta) theta_dot)^2) + 1/2 I_theta theta_dot^2,
    V = m_p g h_c cos(theta),  B = [1, -1/N]^T.

    The motor torque tau acts on the wheels and its reaction -tau/N on the body (N = 10;
    eq 54 prints -tau, which does not reproduce eq 62).  m_w = 0.25 kg: Table 4 omits it,
    chapter 4's value is the one that reproduces eq 62.  C is the Christoffel choice, equal to
    eq 54's printed C.
    """
    s = _segbot_holonomic_symbols()
    psid, th, thd = s["psi_dot"], s["theta"], s["theta_dot"]
    mp, mw, R, hc, It, N, g = (s[k] for k in ("m_p", "m_w", "R", "h_c", "I_theta", "N", "g"))
    T = (
        1.5 * mw * R**2 * psid**2
        + 0.5 * mp * ((R * psid + thd * ca.cos(th) * hc) ** 2 + (thd * ca.sin(th) * hc) ** 2)
        + 0.5 * It * thd**2
    )
    V = hc * ca.cos(th) * mp * g
    return Model.declare(
        "segbot-holonomic",
        s,
        T,
        V,
        [[1], [-1 / N]],
        units=dict(m_p="kg", m_w="kg", R="m", h_c="m", I_theta="kg m^2", N="1", g="m/s^2"),
        description="two-wheeled balancing robot moving straight, reaction torque -tau/N on the body",
        reference="thesis eq 54-62, Table 4",
        positive=_POSITIVE["segbot-holonomic"],
    )


def _segbot_holonomic_symbols() -> Symbols:
    return Symbols(
        ["psi", "theta"],
        dict(m_p=1.0, m_w=0.25, R=0.1016, h_c=0.3, I_theta=0.0027, N=10.0, g=_G),
        ["tau"],
    )


def rolling_wheel() -> Model:
    r"""Rolling disk with lean and drive torques (thesis eq 76-77, Appendix A, Table 5).

    Full coordinates (X, Y, psi, theta, phi), contact point (X, Y); wheel centre
    r = (X + R sin(theta) sin(phi), Y - R sin(theta) cos(phi), R cos(theta)), body rates
    omega = (theta_dot, psi_dot + phi_dot sin(theta), phi_dot cos(theta)), thin disk
    J1 = J3 = m R^2 / 4, J2 = m R^2 / 2.

    T = 1/2 m |r_dot|^2 + 1/2 (J1 w1^2 + J2 w2^2 + J3 w3^2),  V = m g R cos(theta),
    rolling constraints X_dot = R psi_dot cos(phi), Y_dot = R psi_dot sin(phi) (eq 77),
    B = [[1, 0], [0, 1], [0, 0]].

    The reduced M has M22 = 5/4 m R^2 (Appendix A's Maple output); printed eq 76 says 5/2, a
    typo.  C = Christoffel(M) + S with S skew (docs/conventions.md); eq 76's printed C reproduces
    C q_dot but is not skew.
    """
    s = _rolling_wheel_symbols()
    X, Y, _psi, th, ph = s["X"], s["Y"], s["psi"], s["theta"], s["phi"]
    Xd, Yd, psid, thd, phd = s["X_dot"], s["Y_dot"], s["psi_dot"], s["theta_dot"], s["phi_dot"]
    m, R, g = s["m"], s["R"], s["g"]
    r = ca.vertcat(X + R * ca.sin(th) * ca.sin(ph), Y - R * ca.sin(th) * ca.cos(ph), R * ca.cos(th))
    v = _velocity(r, ca.vertcat(X, Y, th, ph), ca.vertcat(Xd, Yd, thd, phd))
    w = ca.vertcat(thd, psid + phd * ca.sin(th), phd * ca.cos(th))
    J1, J2, J3 = m * R**2 / 4, m * R**2 / 2, m * R**2 / 4
    T = 0.5 * m * ca.sumsqr(v) + 0.5 * (J1 * w[0] ** 2 + J2 * w[1] ** 2 + J3 * w[2] ** 2)
    V = m * g * R * ca.cos(th)
    return Model.declare(
        "rolling-wheel",
        s,
        T,
        V,
        [[1, 0], [0, 1], [0, 0]],
        eliminated_rates={"X": R * psid * ca.cos(ph), "Y": R * psid * ca.sin(ph)},
        units=dict(m="kg", R="m", g="m/s^2"),
        description="rolling disk, drive torque tau1 and lean torque tau2, heading unactuated",
        reference="thesis eq 76-86, Tables 5-6, Appendix A",
        positive=_POSITIVE["rolling-wheel"],
    )


def _rolling_wheel_symbols() -> Symbols:
    return Symbols(["psi", "theta", "phi"], dict(m=5.0, R=0.5, g=_G), ["tau1", "tau2"], eliminated=["X", "Y"])


def _segbot_pendulum(s, phi, phid):
    """Translational + rotational kinetic energy of the Segbot body (thesis eq 100-103)."""
    X, Y, th = s["X"], s["Y"], s["theta"]
    mp, hc, R = s["m_p"], s["h_c"], s["R"]
    I1, I2, I3 = s["I1"], s["I2"], s["I3"]
    rp = ca.vertcat(X + hc * ca.sin(th) * ca.cos(phi), Y + hc * ca.sin(th) * ca.sin(phi), R + hc * ca.cos(th))
    # phi is an expression of (psi_r, psi_l), so the chain rule carries its rate.
    v = _velocity(rp, ca.vertcat(X, Y, s.q), ca.vertcat(s["X_dot"], s["Y_dot"], s.q_dot))
    thd = s["theta_dot"]
    rot = 0.5 * (I1 * ca.sin(th) ** 2 * phid**2 + I2 * thd**2 + I3 * ca.cos(th) ** 2 * phid**2)
    return 0.5 * mp * ca.sumsqr(v) + rot


def segbot() -> Model:
    r"""Non-holonomic Segbot (thesis eq 91-96, Table 7, Appendix B Maple sheet).

    Coordinates (psi_r, psi_l, theta); phi = R (psi_r - psi_l) / W is a holonomic substitution
    (eq 91) and X, Y are eliminated with X_dot = R/2 (psi_r_dot + psi_l_dot) cos(phi),
    Y_dot = ... sin(phi) (eq 93).  Wheels: 3/4 m_w R^2 psi_dot^2 + 1/8 m_w R^2 phi_dot^2 each;
    body: eq 103 with centre of mass (X + h_c sin(theta) cos(phi), Y + h_c sin(theta) sin(phi),
    R + h_c cos(theta)); V = m_p g h_c cos(theta).

    Torques [tau_r, tau_l, -(tau_r + tau_l)/N] with N = 10 as in Appendix B (eq 94 prints it
    without N, which does not reproduce eq 96).  Table 7 gives I1 = 0.0094, the Appendix B
    sheet uses 0.0049; I1 does not enter the linearisation at rest.  C = Christoffel + skew S.
    """
    s = _segbot_symbols()
    R, mw, N = s["R"], s["m_w"], s["N"]
    phi = s["phi"]
    phid = s["phi_dot"]
    wheels = sum(0.75 * mw * R**2 * s[w] ** 2 + 0.125 * mw * R**2 * phid**2 for w in ("psi_r_dot", "psi_l_dot"))
    T = wheels + _segbot_pendulum(s, phi, phid)
    V = s["h_c"] * ca.cos(s["theta"]) * s["m_p"] * s["g"]
    v = R * (s["psi_r_dot"] + s["psi_l_dot"]) / 2
    return Model.declare(
        "segbot",
        s,
        T,
        V,
        [[1, 0], [0, 1], [-1 / N, -1 / N]],
        eliminated_rates={"X": v * ca.cos(phi), "Y": v * ca.sin(phi)},
        units=dict(m_w="kg", m_p="kg", R="m", h_c="m", I1="kg m^2", I2="kg m^2", I3="kg m^2", W="m", N="1", g="m/s^2"),
        description="two-wheeled balancing robot in the plane, reaction torque -(tau_r + tau_l)/N on the body",
        reference="thesis eq 91-98, Tables 7-8, Appendix B",
        positive=_POSITIVE["segbot"],
    )


def _heading(s: Symbols) -> Symbols:
    """The Segbot's heading phi = R (psi_r - psi_l) / W (eq 91), a holonomic substitution."""
    s.define("phi", s["R"] * (s["psi_r"] - s["psi_l"]) / s["W"])
    return s


def _segbot_symbols() -> Symbols:
    return _heading(
        Symbols(
            ["psi_r", "psi_l", "theta"],
            dict(m_w=0.25, m_p=1.0, R=0.1016, h_c=0.15, I1=0.0094, I2=0.0079, I3=0.0023, W=0.15, N=10.0, g=_G),
            ["tau_r", "tau_l"],
            eliminated=["X", "Y"],
        )
    )


def segbot_hw() -> Model:
    r"""The Segbot as built (thesis chapter 5, eq 99-109, Table 11).

    As :func:`segbot`, but each wheel's energy is 1/2 (J + m_w R^2) psi_dot^2 with J the
    combined wheel, gearbox and motor inertia (eq 99; the wheels' yaw inertia is lumped into
    I1, I3), the body takes -(tau_r + tau_l) (eq 109), and the viscous damping of eq 109,
    Cd = [[b_w, 0, 0], [0, b_w, 0], [-b_w, -b_w, 0]], with b_w = 0 by default (the thesis
    compensates it through the back-emf term and gives no value).  The motor constants of
    Table 11 (K_b, K_t, R_a) and the supply voltage V_s = 12.08 V (chapter 5) are parameters
    for the duty-cycle model (eq 110-113).  W = 0.16375 m: Table 11 prints 0.1639, but the
    linearisation printed after eq 119 (B entries 696.232, 148.883) is reproduced by 0.16375
    only (0.1639 gives 696.279, 148.836); chapter 5's gains (eq 125-126) use 0.16375 too.
    C = Christoffel + skew S, as for :func:`segbot`.
    """
    s = _segbot_hw_symbols()
    R, mw, J, bw = s["R"], s["m_w"], s["J"], s["b_w"]
    phi = s["phi"]
    phid = s["phi_dot"]
    wheels = sum(0.5 * (J + mw * R**2) * s[w] ** 2 for w in ("psi_r_dot", "psi_l_dot"))
    T = wheels + _segbot_pendulum(s, phi, phid)
    V = s["h_c"] * ca.cos(s["theta"]) * s["m_p"] * s["g"]
    v = R * (s["psi_r_dot"] + s["psi_l_dot"]) / 2
    return Model.declare(
        "segbot-hw",
        s,
        T,
        V,
        [[1, 0], [0, 1], [-1, -1]],
        damping=[[bw, 0, 0], [0, bw, 0], [-bw, -bw, 0]],
        eliminated_rates={"X": v * ca.cos(phi), "Y": v * ca.sin(phi)},
        units=dict(
            J="kg m^2",
            I1="kg m^2",
            I2="kg m^2",
            I3="kg m^2",
            W="m",
            m_w="kg",
            R="m",
            m_p="kg",
            h_c="m",
            g="m/s^2",
            K_b="V s/rad",
            K_t="N m/A",
            R_a="ohm",
            V_s="V",
            b_w="N m s/rad",
        ),
        description="the Segbot hardware: wheel/gearbox/motor inertia J, motor constants, reaction -(tau_r + tau_l)",
        reference="thesis chapter 5, eq 99-125, Table 11",
        positive=_POSITIVE["segbot-hw"],
    )


def _segbot_hw_symbols() -> Symbols:
    s = Symbols(
        ["psi_r", "psi_l", "theta"],
        dict(
            J=0.00157,
            I1=0.00153,
            I2=0.00111,
            I3=0.00089,
            W=0.16375,
            m_w=0.0332,
            R=0.0508,
            m_p=1.2398,
            h_c=0.0746,
            g=_G,
            K_b=0.594,
            K_t=0.594,
            R_a=12.36,
            V_s=12.08,
            b_w=0.0,
        ),
        ["tau_r", "tau_l"],
        eliminated=["X", "Y"],
    )
    return _heading(s)


def _double_pendulum(name: str, actuated: int) -> Model:
    s = _double_pendulum_symbols()
    q1, q2, d1, d2 = s["q1"], s["q2"], s["q1_dot"], s["q2_dot"]
    m1, m2, l1, lc1, lc2, I1, I2, g = (s[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    T = (
        0.5 * (I1 + m1 * lc1**2) * d1**2
        + 0.5 * m2 * (l1**2 * d1**2 + lc2**2 * (d1 + d2) ** 2 + 2 * l1 * lc2 * ca.cos(q2) * d1 * (d1 + d2))
        + 0.5 * I2 * (d1 + d2) ** 2
    )
    V = -m1 * g * lc1 * ca.cos(q1) - m2 * g * (l1 * ca.cos(q1) + lc2 * ca.cos(q1 + q2))
    B = [[0], [1]] if actuated == 2 else [[1], [0]]
    return Model.declare(
        name,
        s,
        T,
        V,
        B,
        units=dict(m1="kg", m2="kg", l1="m", lc1="m", lc2="m", I1="kg m^2", I2="kg m^2", g="m/s^2"),
        description=f"two-link pendulum, torque at joint {actuated}; angles from the downward vertical",
        reference="classic check (Spong 1995 parameters), not in the thesis",
        positive=_POSITIVE[name],
    )


def _double_pendulum_symbols() -> Symbols:
    return Symbols(
        ["q1", "q2"],
        dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=0.083, I2=0.33, g=_G),
        ["tau"],
    )


def acrobot() -> Model:
    r"""Acrobot: two-link pendulum actuated at the elbow (Spong 1995 parameters).

    T = 1/2 (I1 + m1 lc1^2) q1_dot^2 + 1/2 m2 (l1^2 q1_dot^2 + lc2^2 (q1_dot + q2_dot)^2
        + 2 l1 lc2 cos(q2) q1_dot (q1_dot + q2_dot)) + 1/2 I2 (q1_dot + q2_dot)^2,
    V = -m1 g lc1 cos(q1) - m2 g (l1 cos(q1) + lc2 cos(q1 + q2)),  B = [0, 1]^T.
    C is the Christoffel choice, which equals Spong's h-matrix form.
    """
    return _double_pendulum("acrobot", 2)


def pendubot() -> Model:
    """Pendubot: the acrobot's energies with the torque at the shoulder, B = [1, 0]^T; Christoffel C."""
    return _double_pendulum("pendubot", 1)


#: Name of the DC motor model (``usmc identify dc-motor``).
MOTOR_MODEL = "dc-motor"

#: Thesis values: K_t = K_b and R_a from Table 10's "From Motor Data", J its result, V_s = 11.94 V.
THESIS_MOTOR = {"J": 0.00157, "K_t": 0.594198, "K_b": 0.594198, "R_a": 12.35609, "V_s": 11.94, "b_v": 0.0}


def _dc_motor_symbols() -> Symbols:
    return Symbols(["psi"], THESIS_MOTOR, ["D"])


def dc_motor() -> Model:
    """The wheel driven by a DC motor through a PWM driver (thesis eq 110-113).

    With the armature inductance neglected (eq 111 -> eq 112, i_a = (V - K_b psi_dot) / R_a),
    the torque tau = K_t i_a (eq 110) at the duty cycle D of a driver on a supply V_s (V = V_s D,
    eq 113) drives the wheel inertia J: J psi_ddot = K_t (V_s D - K_b psi_dot) / R_a - b_v psi_dot.
    As a Lagrangian model T = 1/2 J psi_dot^2, V = 0, B = K_t V_s / R_a, Cd = K_t K_b / R_a + b_v;
    the Christoffel C is 0 (M is constant).  The thesis lumps viscous friction into the back-emf
    term, so ``b_v`` defaults to 0.  Definitions ``i_a`` (armature current, eq 112) and ``tau``
    (motor torque, eq 110) can be named in data headers.
    """
    s = _dc_motor_symbols()
    J, K_t, K_b, R_a, V_s, b_v = (s[k] for k in ("J", "K_t", "K_b", "R_a", "V_s", "b_v"))
    psi_dot, D = s["psi_dot"], s["D"]
    i_a = s.define("i_a", (V_s * D - K_b * psi_dot) / R_a)
    s.define("tau", K_t * i_a)
    return Model.declare(
        MOTOR_MODEL,
        s,
        0.5 * J * psi_dot**2,
        0,
        [[K_t * V_s / R_a]],
        damping=[[K_t * K_b / R_a + b_v]],
        units=dict(J="kg m^2", K_t="N m/A", K_b="V s/rad", R_a="ohm", V_s="V", b_v="N m s/rad", D="1"),
        positive=_POSITIVE[MOTOR_MODEL],
        description="wheel on a DC motor driven at duty cycle D from a supply V_s",
        reference="thesis eq 110-113",
    )


BUILTIN = {
    "cart-pole": cart_pole,
    "segbot-holonomic": segbot_holonomic,
    "rolling-wheel": rolling_wheel,
    "segbot": segbot,
    "segbot-hw": segbot_hw,
    "acrobot": acrobot,
    "pendubot": pendubot,
    MOTOR_MODEL: dc_motor,
}

#: Parameters that must be positive (masses, lengths, inertias, gravity, motor constants).
_POSITIVE: dict[str, tuple[str, ...]] = {
    "cart-pole": ("Mm", "m_p", "l", "J", "g"),
    "segbot-holonomic": ("m_p", "m_w", "R", "h_c", "I_theta", "N", "g"),
    "rolling-wheel": ("m", "R", "g"),
    "segbot": ("m_w", "m_p", "R", "h_c", "I1", "I2", "I3", "W", "N", "g"),
    "segbot-hw": ("J", "I1", "I2", "I3", "W", "m_w", "R", "m_p", "h_c", "g", "K_b", "K_t", "R_a", "V_s"),
    "acrobot": ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"),
    "pendubot": ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"),
    MOTOR_MODEL: ("J", "K_t", "K_b", "R_a", "V_s"),
}

_SYMBOLS: dict[str, Callable[[], Symbols]] = {
    "cart-pole": _cart_pole_symbols,
    "segbot-holonomic": _segbot_holonomic_symbols,
    "rolling-wheel": _rolling_wheel_symbols,
    "segbot": _segbot_symbols,
    "segbot-hw": _segbot_hw_symbols,
    "acrobot": _double_pendulum_symbols,
    "pendubot": _double_pendulum_symbols,
    MOTOR_MODEL: _dc_motor_symbols,
}


def builtin_signature(name: str) -> ModelSignature:
    """The names of a built-in model without deriving it (for checks before derivation)."""
    return ModelSignature.of(name, _SYMBOLS[name](), _POSITIVE[name])
