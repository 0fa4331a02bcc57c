"""Honest verdicts: closed-loop stability of what was synthesised, singular laws, simulation
metrics that measure tracking, the audit's depth, strict JSON everywhere.

Reference values are derived independently: closed-form ZOH of a double integrator, the
closed loop assembled by hand for a scalar plant with a controller state, scipy's
``cont2discrete`` for the sampled Segbot loop, known Lie-bracket ranks.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from usmc.errors import SingularLawError
from usmc.jsonio import dumps, loads_strict
from usmc.synth.design.loader import load_design
from usmc.synth.gains.stability import (
    ControllerLinearization,
    Verdict,
    continuous_loop,
    sampled_closed_loop,
    sampled_loop,
    spectral_radius,
    zoh,
)
from usmc.synth.pipeline import synthesize

ROOT = Path(__file__).resolve().parents[1]
BALL_AND_BEAM = ROOT / "examples" / "models" / "ball-and-beam.toml"


def cli(*args):
    from usmc.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


# --- stability module -------------------------------------------------------------------------


def test_zoh_of_a_double_integrator_is_the_closed_form():
    dt = 0.05
    Phi, Gam = zoh([[0, 1], [0, 0]], [[0], [1]], dt)
    assert np.allclose(Phi, [[1, dt], [0, 1]], atol=1e-15)
    assert np.allclose(Gam, [[dt**2 / 2], [dt]], atol=1e-15)


def test_sampled_loop_with_a_controller_state_matches_the_hand_assembly():
    """x' = a x + b u, u = -k x - kz z, z' = c x + d z: [[e^{a dt} - g k, -g kz], [dt c, 1 + dt d]]."""
    a, b, k, kz, c, d, dt = 0.7, 2.0, 3.0, 0.5, 1.5, -0.2, 0.01
    ctrl = ControllerLinearization(np.array([[k]]), np.array([[kz]]), np.array([[c]]), np.array([[d]]), ("z",))
    e = math.exp(a * dt)
    g = b * (e - 1) / a
    expected = np.array([[e - g * k, -g * kz], [dt * c, 1 + dt * d]])
    assert np.allclose(sampled_closed_loop([[a]], [[b]], ctrl, dt), expected, rtol=1e-13)


def test_verdicts_and_worst_modes():
    # lightly damped pair 0.1 +- 86j: unstable, worst mode at 86 rad/s with negative damping
    A = np.array([[0.2, -(0.1**2 + 86.0**2)], [1.0, 0.0]])  # s^2 - 0.2 s + (0.01 + 86^2)
    loop = continuous_loop(A, ["a", "b"])
    assert loop.verdict is Verdict.UNSTABLE
    assert loop.worst_mode.eigenvalue == pytest.approx(0.1 + 86j, abs=1e-9)
    assert loop.worst_mode.frequency == pytest.approx(abs(0.1 + 86j), rel=1e-12)
    assert loop.worst_mode.damping == pytest.approx(-0.1 / abs(0.1 + 86j), rel=1e-9)
    assert continuous_loop([[0.0, 1.0], [0.0, -2.0]], ["x", "v"]).verdict is Verdict.MARGINAL
    assert continuous_loop([[-1.0, 1.0], [0.0, -2.0]], ["x", "v"]).verdict is Verdict.STABLE
    z = sampled_loop(np.diag([0.5, -1.2]), 100.0, ["x", "v"])
    assert z.verdict is Verdict.UNSTABLE and z.spectral_radius == pytest.approx(1.2)
    # z = -1.2 at 100 Hz is s = 100 (ln 1.2 + i pi): the continuous equivalent of the worst mode
    assert z.worst_mode.frequency == pytest.approx(100 * abs(complex(math.log(1.2), math.pi)), rel=1e-12)
    assert z.worst_mode.vector == {"v": 1.0}
    assert sampled_loop(np.eye(2), 10.0, ["x", "v"]).verdict is Verdict.MARGINAL


# --- synthesis verdicts -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def figure8():
    return synthesize(load_design("segbot-hw-figure8"))


def test_segbot_hw_figure8_is_unstable_continuous_and_at_100hz(figure8):
    """The inner loop as it runs (the navigation owns the wheels' positions, left out as passive
    states): an 86 rad/s mode with Re > 0, and ZOH at 100 Hz through the duty-cycle motors
    spectral radius 1.137 (scipy's cont2discrete of the plant seen by the held duty agrees).
    Without the motors (torque held) the radius would be 1.178."""
    import scipy.signal

    from usmc.synth.gains.lqr import motor_loop

    syn = figure8
    cont, samp = syn.continuous, syn.sampled
    assert cont.verdict is Verdict.UNSTABLE and samp.verdict is Verdict.UNSTABLE and syn.rate == 100.0
    assert cont.passive == ("psi_r", "psi_l") and samp.passive == ("psi_r", "psi_l")
    worst = cont.worst_mode.eigenvalue
    assert worst.real == pytest.approx(0.1002, abs=2e-4) and worst.imag == pytest.approx(86.355, abs=0.01)
    assert set(cont.worst_mode.vector) >= {"psi_r_dot", "psi_l_dot", "theta_dot"}
    # independent: the static gain without the wheel-position columns on the active states
    K = syn.K_linearized.copy()
    K[:, :2] = 0.0
    keep = [2, 3, 4, 5]
    A_cl = (syn.A - syn.B @ K)[np.ix_(keep, keep)]
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A_cl)), np.sort_complex(cont.eigenvalues))
    motor = motor_loop(syn.design, syn.x0)
    A_v = syn.A - syn.B @ (motor.c[:, None] * motor.Omega)
    K_v = K - motor.c[:, None] * motor.Omega
    Phi, Gam, *_ = scipy.signal.cont2discrete((A_v, syn.B, np.eye(6), np.zeros((6, 2))), 0.01, method="zoh")
    rho = float(np.max(np.abs(np.linalg.eigvals((Phi - Gam @ K_v)[np.ix_(keep, keep)]))))
    assert samp.spectral_radius == pytest.approx(rho, rel=1e-10)
    assert samp.spectral_radius == pytest.approx(1.137, abs=5e-4)
    assert spectral_radius(syn.A, syn.B, K, 0.01) == pytest.approx(1.1784, abs=5e-4)
    data = loads_strict(dumps(syn.gains_json()))
    assert data["closed_loop"]["verdict"] == "unstable" and data["sampled"]["verdict"] == "unstable"
    assert data["sampled"]["rate"] == 100.0 and data["sampled"]["spectral_radius"] > 1


def test_unstable_design_exits_4_and_writes_nothing(tmp_path):
    text = (ROOT / "usmc/synth/design/builtin/segbot-hw-figure8.toml").read_text()
    design = tmp_path / "fig8.toml"
    design.write_text(text.replace("accept_unstable = true", "accept_unstable = false"))
    out = tmp_path / "out"
    result = cli("synthesize", design, "--out", out)
    assert result.exit_code == 4, result.output
    assert "continuous closed loop: unstable" in result.output and "spectral radius 1.13" in result.output
    assert "wrote" not in result.output and not out.exists()


def test_singular_law_names_its_denominator(tmp_path):
    """Ball and beam tracking the ball, beam angle solved at velocity level: the denominator of
    the solve is C[r, alpha] + Kd[r, alpha] = -m r alpha_dot, zero at rest (and all along r = 0)."""
    design = tmp_path / "bb.toml"
    design.write_text(
        f'model = "{BALL_AND_BEAM}"\n[control]\ntracked = ["r"]\nfree = ["alpha"]\n'
        "[gains]\nLambda = [1.0, 1.0]\nKd = [[1.0, 0.0], [0.0, 1.0]]\n"
    )
    with pytest.raises(SingularLawError, match=r"alpha_dot.*m\*.*r|r.*alpha_dot"):
        synthesize(load_design(str(design)))
    out = tmp_path / "out"
    result = cli("synthesize", design, "--out", out)
    assert result.exit_code == 4
    assert "singular at the operating point (r=0, alpha=0, r_dot=0, alpha_dot=0)" in result.output
    assert "alpha_d_dot" in result.output and not out.exists()


# --- simulation metrics ------------------------------------------------------------------------


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        elif isinstance(v, float):
            yield f"{prefix}{k}", v


def test_rolling_wheel_position_error_per_lap():
    from usmc.synth.run import simulate

    res = simulate(load_design("rolling-wheel"), "usmc")
    m = res.metrics
    assert res.verdict == "ok"
    laps = m["position_error"]["laps"]
    assert len(laps) == 2 and laps[0] == pytest.approx(0.254, abs=0.01) and laps[1] < 0.01
    assert m["position_error"]["period"] == pytest.approx(4 * np.pi)
    # planar distance to the path point at the same time, recomputed from the samples
    d = np.hypot(res.qe[:, 0] - res.path[:, 0], res.qe[:, 1] - res.path[:, 1])
    assert m["position_error"]["rms"] == pytest.approx(float(np.sqrt(np.mean(d**2))), rel=1e-12)
    assert "rms_error" not in m  # the navigation sets psi_d = psi, phi_d = phi: zero by construction
    assert 0 < m["heading_error"]["mean"] < m["heading_error"]["max"]
    zeros = [k for k, v in _leaves(m) if v == 0.0 and not k.startswith(("peak_input_time", "window"))]
    assert zeros == []


# --- audit depth --------------------------------------------------------------------------------


def test_audit_cart_pole_deepens_to_full_rank():
    from usmc.models import get_model
    from usmc.models.accessibility import audit

    res = audit(get_model("cart-pole"))
    assert (res.accessibility_rank, res.depth, res.stopped) == (4, 4, "full rank")
    assert res.rank_by_depth == [1, 2, 3, 4]
    fixed = audit(get_model("cart-pole"), depth=3)
    assert fixed.accessibility_rank == 3 and "search cut off: the depth was fixed at 3" in fixed.verdict


@pytest.mark.slow
def test_audit_rolling_wheel_full_reaches_rank_8_at_depth_7():
    from usmc.models import get_model
    from usmc.models.accessibility import audit

    res = audit(get_model("rolling-wheel"), {"psi_dot": 2.0}, full=True)
    assert res.rank_by_depth == [2, 4, 6, 7, 7, 7, 8]
    assert (res.accessibility_rank, res.depth) == (8, 7)


# --- strict JSON ------------------------------------------------------------------------------


def test_jsonio_replaces_non_finite_numbers_with_null_and_a_reason():
    text = dumps({"a": float("inf"), "b": [1.0, float("nan")], "c": {"d": -math.inf}})
    data = loads_strict(text)
    assert data["a"] is None and data["a_reason"] == "not finite (inf)"
    assert data["b"] == [1.0, None] and "[1] nan" in data["b_reason"]
    assert data["c"] == {"d": None, "d_reason": "not finite (-inf)"}
    with pytest.raises(ValueError, match="NaN"):
        loads_strict('{"x": NaN}')


@pytest.mark.parametrize(
    "args",
    [
        ["models", "--json"],
        ["designs", "--json"],
        ["verify", "cart-pole", "--json"],
        ["dynamics", "cart-pole", "--json"],
        ["linearize", "rolling-wheel", "--at", "psi_dot=2", "--json"],
        ["audit", "cart-pole", "--json"],
        ["simulate", "cart-pole-x", "--t-end", "1", "--json"],
    ],
)
def test_every_json_output_is_strict(args):
    result = cli(*args)
    assert result.exit_code == 0, result.output
    loads_strict(result.stdout)


def test_synthesize_json_and_gains_json_are_strict(tmp_path):
    out = tmp_path / "cp"
    result = cli("synthesize", "cart-pole-x", "--out", out, "--json")
    assert result.exit_code == 0, result.output
    data = loads_strict(result.stdout)
    assert data["closed_loop"]["verdict"] == "stable" and data["sampled"]["verdict"] == "stable"
    gains = loads_strict((out / "gains.json").read_text())
    assert gains["sampled"]["spectral_radius"] == pytest.approx(data["sampled"]["spectral_radius"])
    assert json.loads((out / "gains.json").read_text()) == gains
