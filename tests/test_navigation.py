"""Navigational outer loop (thesis eq 64-75) and planar paths, checked symbolically and numerically."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from usmc.models import get_model
from usmc.synth.motion.navigation import error_rates, lyapunov, navigation_law, posture_error, rate_map
from usmc.synth.motion.trajectory import planar_path_function


def lyapunov_rate(law, k, weight=None):
    """V_dot along eq 66 under a navigation law, as a Function of (e, v_d, w_d)."""
    e = ca.SX.sym("e", 3)
    vd, wd = ca.SX.sym("vd"), ca.SX.sym("wd")
    v, w = navigation_law(e[0], e[1], e[2], vd, wd, k, law)
    rates = ca.vertcat(*error_rates(e[0], e[1], e[2], v, w, vd, wd))
    V = (
        lyapunov(e[0], e[1], e[2], k[1])
        if weight is None
        else 0.5 * e[0] ** 2 + 0.5 * e[1] ** 2 + (1 - ca.cos(e[2])) / weight
    )
    Vdot = ca.mtimes(ca.gradient(V, e).T, rates)
    return ca.Function("Vdot", [e, vd, wd], [Vdot])


K = (0.7, 0.3, 2 * np.sqrt(0.3), 0.4, 0.9)


def test_eq72_gives_the_corrected_eq73(rng):
    """V_dot = -k1 e_d^2 - k3/k2 v_d sin^2 - k4 e_d^2 e_l^2 - k5/k2 sin^2 e_l^2 <= 0 (v_d >= 0).

    Eq 73 prints the last term as -k5 sin(phi_e) e_l^2 / k2 (no squares); eq 68 prints the
    heading weight 1/k^2: both are typos, established by this derivation.
    """
    k1, k2, k3, k4, k5 = K
    f = lyapunov_rate("eq72", K)
    printed_differs = False
    for _ in range(200):
        e = rng.uniform(-3, 3, 3)
        vd, wd = rng.uniform(0, 5), rng.uniform(-2, 2)
        ed, el, pe = e
        expected = -k1 * ed**2 - k3 / k2 * vd * np.sin(pe) ** 2 - k4 * ed**2 * el**2 - k5 / k2 * np.sin(pe) ** 2 * el**2
        value = float(f(e, vd, wd))
        assert value == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert value <= 1e-12
        printed = -k1 * ed**2 - k3 / k2 * vd * np.sin(pe) ** 2 - k4 * ed**2 * el**2 - k5 * np.sin(pe) * el**2 / k2
        printed_differs |= abs(printed - value) > 1e-6
    assert printed_differs
    # With eq 68's printed weight 1/k^2 (k = k2) the cross terms do not cancel: V_dot > 0 somewhere.
    g = lyapunov_rate("eq72", K, weight=k2**2)
    worst = max(float(g(rng.uniform(-3, 3, 3), rng.uniform(0, 5), rng.uniform(-2, 2))) for _ in range(500))
    assert worst > 0.1


def test_mfile_law_is_not_eq72(rng):
    """The Appendix A m-file uses k4 e_l^2 and k2 k5 sin(phi_e) e_l^2: V_dot is positive somewhere."""
    f = lyapunov_rate("mfile", K)
    worst = max(float(f(rng.uniform(-3, 3, 3), rng.uniform(0, 5), rng.uniform(-2, 2))) for _ in range(500))
    assert worst > 0.1
    g = lyapunov_rate("mfile", K[:3] + (0.0, 0.0))  # k4 = k5 = 0: Kanayama's eq 70, same as eq 72
    assert max(float(g(rng.uniform(-3, 3, 3), rng.uniform(0, 5), rng.uniform(-2, 2))) for _ in range(200)) <= 1e-12


def test_eq74_linearisation_and_routh_hurwitz(rng):
    """Eq 74-75: the error dynamics linearised at P = 0 have the stated characteristic polynomial."""
    k1, k2, k3 = 1.0, 0.1, 2 * np.sqrt(0.1)
    vd, wd = 2.0, 0.3
    e = ca.SX.sym("e", 3)
    v, w = navigation_law(e[0], e[1], e[2], vd, wd, (k1, k2, k3, 0, 0))
    A = np.array(
        ca.Function("A", [e], [ca.jacobian(ca.vertcat(*error_rates(e[0], e[1], e[2], v, w, vd, wd)), e)])(np.zeros(3))
    )
    assert np.allclose(A, [[-k1, wd, 0], [-wd, 0, vd], [0, -vd * k2, -vd * k3]])
    coeffs = np.poly(A)
    a2, a1, a0 = vd * k3 + k1, vd**2 * k2 + k1 * vd * k3 + wd**2, vd**2 * k1 * k2 + wd**2 * vd * k3
    # Eq 75 prints a2 = v_d k3 + v_d k1 and a0 = v_d^3 k1 k2 + ...: the characteristic polynomial
    # of eq 74 has k1 (not v_d k1) in a2 and v_d^2 k1 k2 in a0.
    assert np.allclose(coeffs, [1, a2, a1, a0])
    assert np.all(np.real(np.linalg.eigvals(A)) < 0)


def test_rate_maps_come_from_the_rolling_constraints():
    """Eq 88 (wheel: psi_dot = v / R, phi_dot = omega) and eq 92 (Segbot) from the same code."""
    v, w = 1.3, -0.4
    wheel = get_model("rolling-wheel")
    _, _, _, solve = rate_map(wheel, ["psi", "phi"], "phi")
    f = ca.Function("f", [wheel.symbols.q, wheel.symbols.q_dot, wheel.symbols.p], [solve(v, w)])
    R = wheel.defaults["R"]
    assert np.allclose(np.array(f([0.1, 0.2, 0.3], [0, 0.5, 0], wheel.p_vector())).ravel(), [v / R, w])
    seg = get_model("segbot")
    _, _, _, solve = rate_map(seg, ["psi_r", "psi_l"], "phi")
    f = ca.Function("f", [seg.symbols.q, seg.symbols.q_dot, seg.symbols.p], [solve(v, w)])
    R, W = seg.defaults["R"], seg.defaults["W"]
    out = np.array(f([0.3, -0.2, 0.1], [0, 0, 0.4], seg.p_vector())).ravel()
    assert np.allclose(out, [(v + W / 2 * w) / R, (v - W / 2 * w) / R])


def test_posture_error_is_the_body_frame_error():
    ed, el, pe = (float(v) for v in posture_error(1.0, 2.0, np.pi / 2, 1.0, 3.0, np.pi / 2 + 0.2))
    assert (ed, el, pe) == pytest.approx((1.0, 0.0, 0.2))  # 1 m ahead along the heading


def test_figure8_equals_eq87_with_its_sign_logic():
    """The smooth Y of the path equals eq 87 with the m-file's branch selection, at sampled t."""
    r, w = 10.0, 0.5
    f = planar_path_function("figure8", r, w)
    for t in np.linspace(0.05, 4 * np.pi / w - 0.05, 97):
        X, Y = (float(v) for v in f(t)[:2])
        x = r * np.sin(w * t)
        dx, ddx = w * r * np.cos(w * t), -(w**2) * r * np.sin(w * t)
        mag = 0.5 * np.sqrt(max(0.0, -4 * x**2 - 2 * r**2 + 2 * np.sqrt(8 * r**2 * x**2 + r**4)))
        if x > 0:
            y = mag if (ddx < 0 and dx > 0) else -mag
        else:
            y = mag if (ddx > 0 and dx < 0) else -mag
        assert X == pytest.approx(x, abs=1e-12)
        assert Y == pytest.approx(y, abs=1e-9)


@pytest.mark.parametrize("kind,r,w", [("figure8", 10.0, 0.5), ("lemniscate", 1.8, 0.2)])
def test_path_derivatives_by_ad_match_finite_differences(kind, r, w):
    f = planar_path_function(kind, r, w)
    h = 1e-5
    for t in np.linspace(0.1, 2 * np.pi / w, 23):
        X0, Y0, v, wd, vdot, wdot, hd = (float(x) for x in f(t))
        Xp, Yp = (float(x) for x in f(t + h)[:2])
        Xm, Ym = (float(x) for x in f(t - h)[:2])
        assert v == pytest.approx(np.hypot((Xp - Xm) / (2 * h), (Yp - Ym) / (2 * h)), rel=1e-6)
        vp, vm = float(f(t + h)[2]), float(f(t - h)[2])
        assert vdot == pytest.approx((vp - vm) / (2 * h), abs=1e-5)
        hp, hm = float(f(t + h)[6]), float(f(t - h)[6])
        dh = (hp - hm + np.pi) % (2 * np.pi) - np.pi
        assert wd == pytest.approx(dh / (2 * h), abs=1e-5)


def test_lemniscate_eq124_start():
    f = planar_path_function("lemniscate", 1.8, 0.2)
    X, Y, v, w, _, _, heading = (float(x) for x in f(0.0))
    assert (X, Y, heading) == pytest.approx((1.8, 0.0, np.pi / 2))
    assert v == pytest.approx(1.8 * 0.2)


def test_position_error_reads_x_and_y_by_name():
    """|p - p_d| takes X and Y by name, whatever order the model eliminates them in; the verdict
    text says when and why a run ended."""
    from usmc.synth.sim.result import SimulationResult

    t = np.linspace(0.0, 1.0, 5)
    X, Y = np.cos(t), 2.0 * np.sin(t)
    path = np.column_stack([X + 0.3, Y - 0.4])  # 0.5 m off everywhere
    z = np.zeros((5, 0))
    res = SimulationResult(
        "d", "usmc", t, np.zeros((5, 4)), np.column_stack([Y, X]), z, z, z, np.zeros(5), np.zeros((5, 2)), path,
        [], ["a", "b", "a_dot", "b_dot"], "diverged", 0.75, "|theta| > pi/2", eliminated=["Y", "X"],
    )  # fmt: skip
    assert np.allclose(res.position_error(), 0.5, rtol=0, atol=1e-15)
    assert np.allclose(res.position_error(path[::-1]), np.hypot(X - path[::-1, 0], Y - path[::-1, 1]), atol=1e-15)
    assert res.outcome == "diverged at t = 0.75 s (|theta| > pi/2)"
    assert replace(res, verdict="ok", t_diverged=None, reason="").outcome == "ok"
