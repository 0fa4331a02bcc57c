"""Built-in models against the thesis's printed equations and Maple output.

Each comparison evaluates both sides at seeded random states; tolerances are 1e-12 relative
(the same closed forms, evaluated in floating point).  Where the thesis prints a typo, the
test asserts the derivation and records the discrepancy in a comment.
"""

import numpy as np
import pytest

from tests.conftest import evaluate
from usmc.models import builtin_names, get_model

TOL = 1e-12


def states(rng, n, count=25):
    for _ in range(count):
        yield rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n)


def test_cart_pole_matches_eq44_and_eq45(rng):
    m = get_model("cart-pole")
    p = m.p_vector()
    Mm, mp, l, J, g = p
    for q, qd in states(rng, 2):
        x, th = q
        xd, thd = qd
        M = np.array([[Mm, -0.5 * mp * l * np.cos(th)], [-0.5 * mp * l * np.cos(th), J]])
        G = np.array([0.0, -0.5 * mp * g * l * np.sin(th)])
        assert np.allclose(evaluate(m, "M", q, p), M, atol=TOL)
        assert np.allclose(evaluate(m, "G", q, p).ravel(), G, atol=TOL)
        Cqd = evaluate(m, "C", q, qd, p) @ qd
        # Eq 44 prints C12 = 1/2 m_p l cos(theta); the Lagrangian gives sin(theta) theta_dot,
        # which is the term eq 45 uses (2 m_p l sin(theta) theta_dot^2 J / (4 J)).
        assert np.allclose(Cqd, [0.5 * mp * l * np.sin(th) * thd**2, 0.0], atol=TOL)
        printed_c12 = 0.5 * mp * l * np.cos(th)
        assert not np.isclose(printed_c12 * thd, Cqd[0], atol=1e-6)
        # Eq 45: collocated PFL force for a desired x acceleration.
        xdd = rng.uniform(-3, 3)
        thdd = (0.5 * mp * l * np.cos(th) * xdd + 0.5 * mp * g * l * np.sin(th)) / J
        tau45 = (
            0.25
            * (
                xdd * (4 * Mm * J - mp**2 * l**2 * np.cos(th) ** 2)
                - mp**2 * l**2 * np.cos(th) * g * np.sin(th)
                + 2 * mp * l * np.sin(th) * thd**2 * J
            )
            / J
        )
        Mq = evaluate(m, "M", q, p)
        tau = Mq[0] @ [xdd, thdd] + Cqd[0] + evaluate(m, "G", q, p).ravel()[0]
        assert tau == pytest.approx(tau45, rel=1e-10, abs=1e-10)


def test_segbot_holonomic_matches_eq54(rng):
    m = get_model("segbot-holonomic")
    p = m.p_vector()
    mp, mw, R, hc, It, N, g = p
    assert (mw, N) == (0.25, 10.0)
    for q, qd in states(rng, 2):
        th = q[1]
        M = np.array(
            [[3 * mw * R**2 + mp * R**2, mp * np.cos(th) * hc * R], [mp * np.cos(th) * hc * R, mp * hc**2 + It]]
        )
        C = np.array([[0, -qd[1] * mp * np.sin(th) * hc * R], [0, 0]])
        G = np.array([0, -hc * np.sin(th) * mp * g])
        assert np.allclose(evaluate(m, "M", q, p), M, atol=TOL)
        assert np.allclose(evaluate(m, "C", q, qd, p), C, atol=TOL)  # Christoffel = eq 54's C
        assert np.allclose(evaluate(m, "G", q, p).ravel(), G, atol=TOL)
    # Eq 54 prints the input as [tau, -tau]; with the gear ratio N the body takes -tau/N
    # (the only version that reproduces eq 62, checked in the synthesis tests).
    assert np.allclose(evaluate(m, "B", [0, 0], p).ravel(), [1, -1 / N])


def test_rolling_wheel_matches_appendix_a_maple(rng):
    m = get_model("rolling-wheel")
    p = m.p_vector()
    mass, R, g = p
    k = mass * R**2
    for q, qd in states(rng, 3):
        th = q[1]
        psid, thd, phid = qd
        M = np.array(
            [
                [1.5 * k, 0, 1.5 * k * np.sin(th)],
                [0, 1.25 * k, 0],
                [1.5 * k * np.sin(th), 0, 1.5 * k - 1.25 * k * np.cos(th) ** 2],
            ]
        )
        Mq = evaluate(m, "M", q, p)
        assert np.allclose(Mq, M, atol=TOL)
        # Printed eq 76 has M22 = 5/2 m R^2; the Maple output (Appendix A, line ~2104) and the
        # derivation give 5/4 m R^2: eq 76 is a typo.
        assert not np.isclose(Mq[1, 1], 2.5 * k)
        G = np.array([0, -R * mass * np.sin(th) * g, 0])
        assert np.allclose(evaluate(m, "G", q, p).ravel(), G, atol=TOL)
        # Maple "C vector" of Appendix A (eq1f..eq3f without M q_ddot, G and tau).
        cv = np.array(
            [
                2.5 * k * thd * np.cos(th) * phid,
                -1.5 * k * np.cos(th) * psid * phid - 1.25 * k * np.sin(th) * phid**2 * np.cos(th),
                0.5 * k * thd * np.cos(th) * (5 * phid * np.sin(th) + psid),
            ]
        )
        C = evaluate(m, "C", q, qd, p)
        assert np.allclose(C @ qd, cv, atol=1e-11)


def test_rolling_wheel_printed_c_is_not_skew(rng):
    """Eq 76's printed C reproduces C q_dot but M_dot - 2C is not skew; ours is (docs/conventions.md)."""
    m = get_model("rolling-wheel")
    mass, R, g = m.p_vector()
    k = mass * R**2
    q, qd = next(states(rng, 3))
    th = q[1]
    psid, thd, phid = qd
    C76 = np.array(
        [
            [0, 2.5 * k * np.cos(th) * phid, 0],
            [0, 0, -1.5 * k * np.cos(th) * psid - 1.25 * k * np.cos(th) * np.sin(th) * phid],
            [0, 0.5 * k * np.cos(th) * (psid + 5 * np.sin(th) * phid), 0],
        ]
    )
    Mdot = np.array(
        [
            [0, 0, 1.5 * k * np.cos(th) * thd],
            [0, 0, 0],
            [1.5 * k * np.cos(th) * thd, 0, 2.5 * k * np.cos(th) * np.sin(th) * thd],
        ]
    )
    C = evaluate(m, "C", q, qd, m.p_vector())
    assert np.allclose(C76 @ qd, C @ qd, atol=1e-11)
    S76, S = Mdot - 2 * C76, Mdot - 2 * C
    assert np.max(np.abs(S76 + S76.T)) > 0.1
    assert np.max(np.abs(S + S.T)) < 1e-12


def segbot_maple(p, q, qd, names):
    v = dict(zip(names, p))
    R, W, mp, hc, mw = v["R"], v["W"], v["m_p"], v["h_c"], v["m_w"]
    I1, I2, I3 = v["I1"], v["I2"], v["I3"]
    th = q[2]
    c, s = np.cos(th), np.sin(th)
    dr, dl, dt = qd
    a = (-2 * I1 - 2 * mp * hc**2 + 2 * I3) * c**2
    M11 = R**2 / (2 * W**2) * (a + (W**2 / 2 + 2 * hc**2) * mp + 3 * mw * W**2 + mw * R**2 + 2 * I1)
    M12 = -(R**2) / (2 * W**2) * (a + (-(W**2) / 2 + 2 * hc**2) * mp + mw * R**2 + 2 * I1)
    M13 = 0.5 * R * mp * hc * c
    M = np.array([[M11, M12, M13], [M12, M11, M13], [M13, M13, I2 + mp * hc**2]])
    cv1 = (
        -R
        * s
        / (2 * W**2)
        * (
            2 * mp * R**2 * hc * dl**2
            + 4 * R * c * dt * I1 * dl
            - 4 * R * c * dt * I1 * dr
            - 4 * R * c * dt * I3 * dl
            + 4 * R * c * dt * I3 * dr
            - 2 * R**2 * mp * hc * dr * dl
            + mp * hc * dt**2 * W**2
            + 4 * R * c * dt * mp * hc**2 * dl
            - 4 * R * c * dt * mp * hc**2 * dr
        )
    )
    cv2 = (
        R
        * s
        / (2 * W**2)
        * (
            4 * R * c * dt * I1 * dl
            - 4 * R * c * dt * I1 * dr
            - 4 * R * c * dt * I3 * dl
            + 4 * R * c * dt * I3 * dr
            + 2 * R**2 * mp * hc * dr * dl
            - mp * hc * dt**2 * W**2
            + 4 * R * c * dt * mp * hc**2 * dl
            - 4 * R * c * dt * mp * hc**2 * dr
            - 2 * mp * R**2 * hc * dr**2
        )
    )
    cv3 = -(R**2) * s * c * (dl - dr) ** 2 * (I1 - I3 + mp * hc**2) / W**2
    G = np.array([0, 0, -hc * s * mp * v["g"]])
    return M, np.array([cv1, cv2, cv3]), G


def test_segbot_matches_appendix_b_maple(rng):
    m = get_model("segbot")
    p = m.p_vector()
    for q, qd in states(rng, 3):
        M, cv, G = segbot_maple(p, q, qd, m.parameters)
        assert np.allclose(evaluate(m, "M", q, p), M, atol=TOL)
        assert np.allclose(evaluate(m, "C", q, qd, p) @ qd, cv, atol=1e-11)
        assert np.allclose(evaluate(m, "G", q, p).ravel(), G, atol=TOL)
    # Input map of the Maple sheet: the body takes -(tau_r + tau_l)/N (eq 94 omits N).
    assert np.allclose(evaluate(m, "B", [0, 0, 0], p), [[1, 0], [0, 1], [-0.1, -0.1]])


def test_segbot_eq94_c12_needs_r_cubed(rng):
    """Eq 94 prints C12 = sin(theta) R^2 h_c m_p (psi_l_dot - psi_r_dot) / W^2: units kg m^3/s.

    C12 multiplies a wheel rate in a torque equation, so it needs kg m^2/s; Appendix B's
    Maple output has R^3.  Scaling every length by k must scale C12 by k^2.
    """
    m = get_model("segbot")
    p = m.p_vector()
    q, qd = np.array([0.1, -0.2, 0.4]), np.array([0.3, -0.5, 0.2])
    lengths = [k for k in ("R", "h_c", "W") if k in m.parameters]
    inertias = ["I1", "I2", "I3"]
    k = 2.0
    p2 = m.p_vector({**{n: k * m.defaults[n] for n in lengths}, **{n: k**2 * m.defaults[n] for n in inertias}})
    c12 = lambda pp: evaluate(m, "C", q, qd, pp)  # full matrix scales as k^2
    assert np.allclose(c12(p2), k**2 * c12(p), rtol=1e-12, atol=1e-14)
    R, W, mp, hc = (m.defaults[n] for n in ("R", "W", "m_p", "h_c"))
    maple_c12 = -np.sin(q[2]) * R**3 * hc * mp * (qd[1] - qd[0]) / W**2
    printed_c12 = np.sin(q[2]) * R**2 * hc * mp * (qd[1] - qd[0]) / W**2
    assert abs(printed_c12) / abs(maple_c12) == pytest.approx(1 / R)


def test_segbot_hw_matches_eq109(rng):
    m = get_model("segbot-hw")
    v = m.defaults
    R, W, mp, hc, mw, J = v["R"], v["W"], v["m_p"], v["h_c"], v["m_w"], v["J"]
    I1, I2, I3 = v["I1"], v["I2"], v["I3"]
    p = m.p_vector()
    for q, qd in states(rng, 3):
        c = np.cos(q[2])
        M11 = (
            -4 * R**2 * (-I3 + mp * hc**2 + I1) * c**2
            + ((4 * mw + mp) * W**2 + 4 * I1 + 4 * mp * hc**2) * R**2
            + 4 * J * W**2
        ) / (4 * W**2)
        M12 = R**2 * ((-4 * I3 + 4 * mp * hc**2 + 4 * I1) * c**2 + (W**2 - 4 * hc**2) * mp - 4 * I1) / (4 * W**2)
        M13 = R * mp * hc * c / 2
        M = np.array([[M11, M12, M13], [M12, M11, M13], [M13, M13, I2 + mp * hc**2]])
        assert np.allclose(evaluate(m, "M", q, p), M, atol=TOL)
    assert np.allclose(evaluate(m, "B", [0, 0, 0], p), [[1, 0], [0, 1], [-1, -1]])
    bw = 0.3
    Cd = evaluate(m, "Cd", [0, 0, 0], m.p_vector({"b_w": bw}))
    assert np.allclose(Cd, [[bw, 0, 0], [0, bw, 0], [-bw, -bw, 0]])


@pytest.mark.parametrize("name", builtin_names())
def test_every_model_has_documented_c_and_reference(name):
    m = get_model(name)
    assert m.c_choice in ("christoffel", "christoffel+skew")
    assert m.reference and m.description
    assert set(m.units) - set(m.inputs) == set(m.parameters)  # an input may state its unit (D: 1)
    from usmc.models import library

    assert "Christoffel" in library.BUILTIN[name].__doc__  # each model documents its C


def test_acrobot_and_pendubot_closed_form(rng):
    """Spong's acrobot M(q): d11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 c2) + I1 + I2."""
    for name, B in (("acrobot", [0, 1]), ("pendubot", [1, 0])):
        m = get_model(name)
        v = m.defaults
        p = m.p_vector()
        for q, qd in states(rng, 2, 5):
            c2 = np.cos(q[1])
            d11 = (
                v["m1"] * v["lc1"] ** 2
                + v["m2"] * (v["l1"] ** 2 + v["lc2"] ** 2 + 2 * v["l1"] * v["lc2"] * c2)
                + v["I1"]
                + v["I2"]
            )
            d12 = v["m2"] * (v["lc2"] ** 2 + v["l1"] * v["lc2"] * c2) + v["I2"]
            d22 = v["m2"] * v["lc2"] ** 2 + v["I2"]
            assert np.allclose(evaluate(m, "M", q, p), [[d11, d12], [d12, d22]], atol=TOL)
            h = -v["m2"] * v["l1"] * v["lc2"] * np.sin(q[1])
            Cspong = np.array([[h * qd[1], h * qd[1] + h * qd[0]], [-h * qd[0], 0]])
            assert np.allclose(evaluate(m, "C", q, qd, p), Cspong, atol=TOL)
        assert np.allclose(evaluate(m, "B", [0, 0], p).ravel(), B)


def test_dc_motor_is_a_built_in_model_with_the_motor_equation():
    """J psi_ddot = K_t (V_s D - K_b psi_dot) / R_a - b_v psi_dot (thesis eq 110-113), by hand."""
    from typer.testing import CliRunner

    from usmc.cli import app

    m = get_model("dc-motor")
    v = {**m.defaults, "b_v": 0.002}
    p = m.p_vector({"b_v": 0.002})
    qdd = float(np.array(m.dynamics.functions["q_ddot"](q=[0.3], q_dot=[2.0], u=[0.5], p=p)["q_ddot"]).item())
    by_hand = (v["K_t"] * (v["V_s"] * 0.5 - v["K_b"] * 2.0) / v["R_a"] - v["b_v"] * 2.0) / v["J"]
    assert qdd == pytest.approx(by_hand, rel=1e-12)
    result = CliRunner().invoke(app, ["models", "dc-motor", "--json"])
    assert result.exit_code == 0, result.stderr
    assert '"inputs": [\n    "D"\n  ]' in result.stdout
