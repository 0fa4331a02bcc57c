"""Adaptive USMC (thesis eq 38-43) and the baselines, simulated.

Numbers asserted are what this package's simulation shows; where it differs from the thesis
the comment says so.
"""

from dataclasses import replace

import numpy as np
import pytest

from usmc.errors import DesignError
from usmc.models import get_model
from usmc.synth.design.loader import design_from_dict, load_design
from usmc.synth.law.usmc import build_law
from usmc.synth.run import simulate


def test_regressor_of_the_cart_pole_mass():
    """Y = d(M q_r_ddot + C q_r_dot + G)/dMm = [q_r_ddot_x, 0]^T."""
    model = get_model("cart-pole")
    law = build_law(model, ["x"], ["theta"], adaptive=("Mm",), gamma=(0.1,))
    Y = np.array(law.regressor([0.1, 0.3], [0.5, -1.0], [0.2, 0.7], [1.5, -2.5], model.p_vector()))
    assert np.allclose(Y.ravel(), [1.5, 0.0])
    assert law.z_names == ["a:Mm"]


def test_law_must_be_linear_in_the_adaptive_parameters():
    with pytest.raises(DesignError, match="adaptive parameter 'R'.*not linear"):
        build_law(get_model("segbot-holonomic"), ["psi"], ["theta"], adaptive=("R",), gamma=(1.0,))


def test_cart_pole_adaptive_keeps_the_pendulum_where_the_fixed_law_loses_it():
    """Thesis Figures 5-7: controller believes Mm = 28 kg, plant 5 kg, x_d = -2 cos(0.5 t)."""
    design = load_design("cart-pole-adaptive")
    fixed = simulate(design, "usmc")
    assert fixed.verdict == "diverged" and fixed.t_diverged < 15
    adaptive = simulate(design, "adaptive")
    assert adaptive.verdict == "ok" and adaptive.t[-1] == pytest.approx(60.0)
    assert adaptive.metrics["max_abs"]["theta"] < 0.4
    # The estimate does not converge to 5 kg (Slotine and Li: no persistent excitation); with
    # Gamma = 0.1 it runs down to the projection bound of 0.5 kg and stays there.
    assert adaptive.metrics["controller_state_final"]["a:Mm"] == pytest.approx(0.5, abs=1e-3)


def test_eq42_sign_diverges_with_a_constant_free_reference():
    """The Lyapunov (eq 42) sign needs q_r_ddot = d/dt q_r_dot; theta_d = 0 with a solved
    theta_d_ddot breaks that, and in simulation that sign loses the pendulum."""
    design = load_design("cart-pole-adaptive")
    lyapunov = replace(design, adaptive=replace(design.adaptive, sign=-1.0))
    res = simulate(lyapunov, "adaptive")
    assert res.verdict == "diverged" and res.t_diverged < 5


def test_thesis_x_d_is_too_fast_even_with_the_exact_mass():
    design = load_design("cart-pole-x")  # x_d = -2 cos 2t, Table 2, exact Mm
    res = simulate(design, "usmc")
    assert res.verdict == "diverged"
    assert res.t_diverged == pytest.approx(1.46, abs=0.1)  # the independent run: about 1.4-1.5 s


def test_collocated_pfl_tracks_x_exactly_and_loses_theta():
    design = load_design("cart-pole-x")
    res = simulate(design, "pfl-collocated")
    x, xd = res.x[:, 0], res.desired[:, 0]
    assert np.max(np.abs(x - xd)) < 1e-6
    assert res.verdict == "diverged" and "theta" in res.reason


def test_noncollocated_pfl_tracks_theta_and_lets_x_drift():
    """Thesis Figure 4: theta tracked perfectly, x grows; USMC keeps x near 0."""
    design = load_design("cart-pole-theta")
    pfl = simulate(design, "pfl-noncollocated")
    th, thd = pfl.x[:, 1], pfl.desired[:, 1]
    assert np.max(np.abs(th - thd)) < 1e-6
    assert pfl.metrics["max_abs"]["x"] > 10
    usmc = simulate(design, "usmc")
    assert usmc.verdict == "ok"
    assert usmc.metrics["max_abs"]["x"] < 3
    # "reasonably well" (thesis): rms error about half the 5 deg amplitude with omega = 1 rad/s
    assert usmc.metrics["rms_error"]["theta"] < 0.06


def test_pfl_needs_a_simply_underactuated_model():
    with pytest.raises(DesignError, match="simply underactuated"):
        simulate(load_design("segbot-holonomic"), "pfl-collocated", t_end=0.1)


def test_holonomic_segbot_usmc_survives_70_degrees_linear_does_not():
    """Thesis Figures 11-12: from theta(0) = 70 deg the USMC law tracks, its linearisation diverges."""
    design = load_design("segbot-holonomic")
    usmc = simulate(design, "usmc")
    assert usmc.verdict == "ok"
    late = usmc.t > 5
    assert np.max(np.abs(usmc.x[late, 1])) < 0.2  # lean bounded after the recovery
    assert np.max(np.abs(usmc.x[late, 0] - usmc.desired[late, 0])) < 2.0  # psi tracks within 2 rad
    linear = simulate(design, "linear")
    # The thesis's linear run "reaches a magnitude of 10^4 in less than 0.1 s" (psi, integrated
    # past the fall).  Here the run ends where the robot falls over: |theta| passes pi/2 (the
    # model's lean limit) between 0.07 and 0.08 s, while psi is still below 20 rad.
    assert linear.verdict == "diverged" and linear.t_diverged < 0.1
    assert "theta" in linear.reason
    assert np.max(np.abs(linear.x[:, 1])) > np.pi / 2 > np.max(np.abs(linear.x[linear.t < 0.07, 1]))


def test_exact_free_acceleration_keeps_v_decreasing():
    """Rolling wheel, theta at velocity level (eq 86): theta_d_ddot = 0 (the thesis) lets V rise
    (Figure 26); the exact AD derivative keeps V_dot = -s^T Kd s <= 0 until the run ends."""
    design = design_from_dict(
        {
            "model": "rolling-wheel",
            "control": {"tracked": ["psi", "phi"], "free": ["theta"], "free_reference": "integrated"},
            "gains": {"Lambda": [1.0, 10.0, 1.0], "Kd": [[10, -1, -1], [-1, 10, -1], [-1, -1, 10]]},  # Table 6
            "reference": {"psi": "2*t", "phi": "0.5*t"},  # a steady circle, 2 m radius at 1 m/s
            "simulation": {"t_end": 5.0, "initial": {"psi_dot": 2.0, "phi_dot": 0.5}},
        },
        "circle.toml",
    )
    init = {"psi_dot": 1.0, "phi_dot": 0.0}
    zero = simulate(replace(design, free_acceleration="zero"), "usmc", initial=init, t_end=5)
    exact = simulate(replace(design, free_acceleration="exact"), "usmc", initial=init, t_end=5)
    assert exact.verdict == "ok"
    assert np.max(np.diff(exact.V)) <= 1e-9 * exact.V[0]
    assert zero.metrics["V_decreasing_fraction"] < 0.9
    assert np.max(np.diff(zero.V)) > 1.0
