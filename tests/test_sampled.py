"""Sampled-data synthesis: discrete LQR targets, the motors in the loop, the rate scan.

Reference values are independent of the code under test: closed-form ZOH models fed to
python-control's ``dlqr``, the analytic stability boundary of a scalar sampled loop, and the
gains that the continuous match produced before the sampled path existed.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from usmc.synth.design.loader import load_design
from usmc.synth.gains.lqr import MotorLoop, discrete_lqr_target, motor_loop, sampled_loop_matrix
from usmc.synth.gains.stability import ControllerLinearization, Verdict
from usmc.synth.pipeline import synthesize
from usmc.synth.ratescan import loop_spectral_radius, min_stable_rate, synthesis_loop

control = pytest.importorskip("control")

INNER = ("theta", "psi_r_dot", "psi_l_dot", "theta_dot")
KEEP = [2, 3, 4, 5]  # the inner loop's states of the Segbot (the positions are the navigation's)


def test_double_integrator_discrete_lqr_matches_dlqr_of_closed_form_zoh():
    """x'' = u / m: Phi = [[1, T], [0, 1]], Gamma = [[T^2 / (2 m)], [T / m]] exactly."""
    mass, rate = 2.0, 20.0
    T = 1.0 / rate
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0 / mass]])
    Q, R = np.diag([1.0, 0.5]), np.array([[0.1]])
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Gam = np.array([[T**2 / (2 * mass)], [T / mass]])
    K_ref, _, E_ref = control.dlqr(Phi, Gam, Q, R)
    t = discrete_lqr_target(A, B, Q, R, rate=rate)
    np.testing.assert_allclose(t.K, K_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(t.eigenvalues), np.sort_complex(E_ref), atol=1e-9)
    rho = np.max(np.abs(np.linalg.eigvals(sampled_loop_matrix(A, B, t.K, rate))))
    assert rho == pytest.approx(np.max(np.abs(E_ref)), abs=1e-9)
    # One-sample delay: state [x_k; u_{k-1}], weights blkdiag(Q, 0).
    Pa = np.block([[Phi, Gam], [np.zeros((1, 3))]])
    Ga = np.array([[0.0], [0.0], [1.0]])
    Ka, _, _ = control.dlqr(Pa, Ga, scipy.linalg.block_diag(Q, 0.0), R)
    td = discrete_lqr_target(A, B, Q, R, rate=rate, delay=1)
    np.testing.assert_allclose(td.K, Ka[:, :2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(td.K_u, Ka[:, 2:], rtol=1e-9, atol=1e-12)


def test_scalar_rate_scan_finds_the_analytic_boundary():
    """x' = a x + b u, u = -k x under ZOH at T = 1 / f: x+ = z x with

        z(T) = e^{a T} - (e^{a T} - 1) b k / a = beta - (beta - 1) e^{a T},  beta = b k / a.

    For a > 0 and beta > 1, z falls from 1 (T = 0) through -1 at (beta - 1) e^{a T} = beta + 1:
    the loop is stable iff T < T* = ln((beta + 1) / (beta - 1)) / a, so f* = 1 / T*.
    """
    a, b, k = 3.0, 2.0, 12.0
    beta = b * k / a
    f_star = a / np.log((beta + 1) / (beta - 1))
    ctrl = ControllerLinearization.static([[k]])
    scan = min_stable_rate(lambda f: loop_spectral_radius([[a]], [[b]], ctrl, f), 0.1, 1000.0, points=40)
    assert scan.min_stable_rate == pytest.approx(f_star, rel=1e-8)
    assert not scan.stable_everywhere
    # z(T*) = -1 at the boundary, closed form against the loop matrix.
    z = np.linalg.eigvals(sampled_loop_matrix([[a]], [[b]], [[k]], f_star))[0]
    assert z.real == pytest.approx(-1.0, abs=1e-8)


@pytest.fixture(scope="module")
def thesis():
    return synthesize(load_design("segbot-hw-figure8"))


def test_motor_back_emf_cancels_in_continuous_time_not_sampled(thesis):
    """With exact compensation the continuous loops with and without motors are the same
    matrix; the held duty makes the sampled ones differ (the back-emf acts inside the period)."""
    A, B, ctrl, motor, _ = synthesis_loop(thesis)
    assert motor is not None
    # Omega: omega_r = psi_r_dot - theta_dot, omega_l = psi_l_dot - theta_dot.
    np.testing.assert_array_equal(motor.Omega, [[0, 0, 0, 1, 0, -1], [0, 0, 0, 0, 1, -1]])
    assert motor.g[0] == pytest.approx(0.594 * 12.08 / 12.36, rel=1e-12)
    assert motor.c[0] == pytest.approx(0.594 * 0.594 / 12.36, rel=1e-12)
    Am, Bm = motor.plant(A, B)
    K = ctrl.K_x
    np.testing.assert_allclose(Am - Bm @ motor.v_gain(K), A - B @ K, atol=1e-12)
    rho_motor = loop_spectral_radius(A, B, ctrl, 100.0, 0, motor)
    rho_plain = loop_spectral_radius(A, B, ctrl, 100.0, 0, None)
    assert rho_motor == pytest.approx(1.13696, abs=1e-4)
    assert rho_plain == pytest.approx(1.17843, abs=1e-4)
    # The two agree as T -> 0 (to first order in T the hold is continuous).
    assert abs(loop_spectral_radius(A, B, ctrl, 1e5, 0, motor) - loop_spectral_radius(A, B, ctrl, 1e5)) < 1e-5


def test_thesis_gains_unstable_at_100_hz(thesis):
    assert thesis.sampled is not None and thesis.sampled.verdict is Verdict.UNSTABLE
    assert thesis.sampled.spectral_radius > 1.1
    A, B, ctrl, motor, _ = synthesis_loop(thesis)
    assert loop_spectral_radius(A, B, ctrl, 100.0, 0, motor) > 1.0


@pytest.fixture(scope="module")
def sampled():
    return synthesize(load_design("segbot-hw-figure8-sampled"))


def test_sampled_design_matches_the_100_hz_dlqr_and_is_stable(sampled):
    fit = sampled.sampled_fit
    assert fit is not None and fit.rate == 100.0 and not fit.constraint_active
    assert sampled.exact and fit.stable and fit.spectral_radius < 0.99
    assert np.min(np.linalg.eigvalsh(0.5 * (sampled.Kd + sampled.Kd.T))) > 0
    # Independent target: ZOH of the inner loop's plant through the motors, python-control dlqr.
    A, B = sampled.A[np.ix_(KEEP, KEEP)], sampled.B[KEEP]
    g = 0.594 * 12.08 / 12.36
    c = 0.594 * 0.594 / 12.36
    Om = np.array([[0, 1, 0, -1], [0, 0, 1, -1]], float)  # motor speeds psi_dot - theta_dot
    Am = A - c * B @ Om
    E = scipy.linalg.expm(np.block([[Am, B], [np.zeros((2, 6))]]) * 0.01)
    Phi, Gam = E[:4, :4], E[:4, 4:]
    xm = np.array([0.1, 5.0, 5.0, 2.0])
    K_v, _, E_ref = control.dlqr(Phi, Gam, np.diag(1 / xm**2), np.diag([1 / g**2] * 2))
    K_ref = K_v + c * Om
    np.testing.assert_allclose(sampled.K_linearized[:, KEEP], K_ref, rtol=1e-9, atol=1e-9)
    assert fit.spectral_radius == pytest.approx(np.max(np.abs(E_ref)), abs=1e-9)
    A6, B6, ctrl, motor, _ = synthesis_loop(sampled)
    assert loop_spectral_radius(A6, B6, ctrl, 100.0, 0, motor) == pytest.approx(fit.spectral_radius, abs=1e-9)
    json.loads(json.dumps(sampled.gains_json()["sampled_match"]), parse_constant=_no_constant)


def _no_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


@pytest.mark.slow
def test_sampled_design_constraint_holds_when_rho_max_is_tighter(sampled):
    d = load_design("segbot-hw-figure8-sampled")
    syn = synthesize(replace(d, match=replace(d.match, rho_max=0.97)))
    fit = syn.sampled_fit
    assert fit.constraint_active and fit.stable
    assert fit.spectral_radius <= 0.97 * (1 + 1e-9)
    assert not syn.exact  # the 100 Hz LQR has rho 0.978: no exact match exists under rho <= 0.97
    assert np.min(np.linalg.eigvalsh(0.5 * (syn.Kd + syn.Kd.T))) > 0


@pytest.mark.slow
def test_sampled_design_tracks_the_figure8_at_100_hz(sampled):
    from usmc.synth.run import simulate

    res = simulate(sampled.design, synthesis=sampled)
    assert res.verdict == "ok"
    assert res.metrics["mean_position_error"] <= 0.05
    assert res.metrics["saturated_fraction"] < 0.05


def test_continuous_match_without_rate_has_no_sampled_fit():
    """Without a rate the target is the continuous LQR; the pick's properties are in test_one_answer.py."""
    syn = synthesize(load_design("segbot-matched"))
    assert syn.sampled_fit is None and syn.exact and syn.rate == 100.0


@pytest.mark.slow
def test_rate_scan_of_the_chapter4_segbot_lies_between_100_and_200_hz(tmp_path):
    """The chapter-4 Segbot diverges at 100 Hz and completes at 200 Hz: the boundary is between."""
    from typer.testing import CliRunner

    from usmc.cli import app

    out = tmp_path / "segbot"
    r = CliRunner().invoke(app, ["synthesize", "segbot", "--out", str(out), "--rate-scan", "--json"])
    data = json.loads((out / "gains.json").read_text(), parse_constant=_no_constant) if out.exists() else None
    if data is None:  # the 100 Hz loop is unstable: nothing written, the JSON is on stdout
        data = json.loads(r.stdout[r.stdout.index("{") :], parse_constant=_no_constant)
    f = data["sampled"]["min_stable_rate"]
    assert 100.0 < f < 200.0
    syn = synthesize(load_design("segbot"))
    A, B, ctrl, motor, delay = synthesis_loop(syn)
    assert loop_spectral_radius(A, B, ctrl, f * (1 + 1e-6)) < 1.0 < loop_spectral_radius(A, B, ctrl, f * (1 - 1e-6))


def test_motor_loop_absent_without_actuator():
    d = load_design("segbot-matched")
    assert motor_loop(d, np.zeros(6)) is None
    m = MotorLoop(np.array([2.0]), np.array([0.5]), np.array([[0.0, 1.0]]))
    np.testing.assert_allclose(m.torque_gain(m.v_gain([[3.0, 4.0]])), [[3.0, 4.0]])
