"""The thesis's experiments as built-in designs, each with a quantitative verdict.

Numbers are this package's simulation; comments compare them with the thesis and with the
independent run quoted in an earlier note.  Each test runs in seconds.
"""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from usmc.models import get_model
from usmc.models.linearise import linearize
from usmc.synth.design.loader import load_design
from usmc.synth.gains.stability import spectral_radius
from usmc.synth.run import simulate

LAP = 4 * np.pi  # 2 pi / omega with omega = 0.5 rad/s


def laps(res, period):
    e = res.position_error()
    return float(np.mean(e[res.t <= period])), float(np.mean(e[res.t > period]))


def with_acceleration(design, acc):
    return replace(design, navigation={**design.navigation, "acceleration": acc})


def test_rolling_wheel_figure8_converges_with_navigation():
    """Table 5-6, k1 = 1, k2 = 0.1, start (-2, 0.8, pi/3): the independent run found 0.25 m on the
    first lap and 0.008 m on the second with the commanded-rate derivative."""
    design = load_design("rolling-wheel")
    res = simulate(design)
    assert res.verdict == "ok"
    first, second = laps(res, LAP)
    assert first == pytest.approx(0.25, abs=0.03)
    assert second < 0.01
    assert res.metrics["max_abs"]["theta"] < 0.8


def test_rolling_wheel_acceleration_options_and_open_loop():
    design = load_design("rolling-wheel")
    zero = simulate(with_acceleration(design, "zero"))
    first, second = laps(zero, LAP)
    assert zero.verdict == "ok"
    assert first == pytest.approx(0.33, abs=0.03) and second == pytest.approx(0.2, abs=0.05)  # run: 0.33, 0.17
    exact = simulate(with_acceleration(design, "exact"), t_end=10.0)
    assert exact.verdict == "diverged" and exact.t_diverged == pytest.approx(8.6, abs=0.6)  # "falls at about 8.5 s"
    open_loop = simulate(design, navigation=False)
    first, second = laps(open_loop, LAP)
    assert first == pytest.approx(2.8, abs=0.1) and second == pytest.approx(2.8, abs=0.1)  # Figure 14: no convergence


def test_segbot_figure8_bounded_tracking():
    """Tables 7-8, start (-1, 0, pi/3) at rest: bounded, the second lap closer (Figures 28-29)."""
    res = simulate(load_design("segbot"))
    assert res.verdict == "ok"
    first, second = laps(res, LAP)
    assert second < first and second < 0.5
    assert res.metrics["max_abs"]["theta"] < 0.7


def test_cart_pole_x_slow_usmc_keeps_theta_collocated_pfl_does_not():
    design = load_design("cart-pole-x-slow")
    usmc = simulate(design)
    assert usmc.verdict == "ok" and usmc.metrics["max_abs"]["theta"] < np.radians(20)
    pfl = simulate(design, "pfl-collocated")
    assert pfl.verdict == "diverged" and "theta" in pfl.reason
    assert np.max(np.abs(pfl.x[:, 0] - pfl.desired[:, 0])) < 1e-6  # x tracked exactly while theta falls


def test_eq122_fast_mode_and_100hz_spectral_radius():
    """Eq 122 leaves an almost undamped ~86 rad/s mode; 100 Hz ZOH sampling makes it unstable.

    The issue quotes a radius of 1.154; this package's exact ZOH discretisation of the same
    linearisation gives 1.176 (the fast mode is unstable either way)."""
    lin = linearize(get_model("segbot-hw"))
    K = -np.array([[0, 0.12, 10.27, 0.026, 0.14, 0.19], [0.12, 0, 10.27, 0.14, 0.026, 0.19]])
    eig = np.linalg.eigvals(lin.A - lin.B @ K)
    fast = eig[np.argmax(np.abs(eig.imag))]
    # Real part +0.0086 1/s: "almost undamped" is in fact marginally unstable even continuously.
    assert abs(fast.imag) == pytest.approx(85.8, abs=0.5) and 0 < fast.real < 0.02
    rho = spectral_radius(lin.A, lin.B, K, 0.01)
    assert rho == pytest.approx(1.176, abs=0.002)
    assert spectral_radius(lin.A, lin.B, K, 0.001) < 1.01 < rho


def test_segbot_hw_figure8_at_100hz_with_motors():
    """Eq 124-126 at 100 Hz with duty saturation: USMC slightly better than the linear inner loop
    (Table 12's ordering; the robot measured 0.106 / 0.118 m with eq 126's gains)."""
    design = load_design("segbot-hw-figure8")
    usmc = simulate(design, "usmc")
    linear = simulate(design, "linear")
    for res in (usmc, linear):
        # bounded by the duty saturation, but the thesis's gains are unstable sampled at 100 Hz
        assert res.metrics["spectral_radius"] > 1.0
        assert res.verdict == "unstable" and res.t_diverged is None
        assert res.metrics["window"] == pytest.approx([np.pi * 10, np.pi * 20])
        assert 0.5 < res.metrics["saturated_fraction"] < 0.9
    assert usmc.metrics["mean_position_error"] < linear.metrics["mean_position_error"]
    assert usmc.metrics["mean_position_error"] == pytest.approx(0.26, abs=0.03)


def test_back_emf_on_the_absolute_wheel_speed_tracks_worse():
    """The independent run: 0.47 m with the duty saturated 84% of the time (USMC)."""
    design = load_design("segbot-hw-figure8")
    absolute = replace(design, actuator={**design.actuator, "speed": {"tau_r": "psi_r_dot", "tau_l": "psi_l_dot"}})
    res = simulate(absolute, "usmc")
    assert res.metrics["mean_position_error"] == pytest.approx(0.47, abs=0.02)
    assert res.metrics["saturated_fraction"] == pytest.approx(0.84, abs=0.02)


def test_printed_eq119_duty_cycle_diverges_at_once():
    design = load_design("segbot-hw-figure8")
    eq119 = replace(design, actuator={**design.actuator, "duty": "eq119"})
    res = simulate(eq119, "usmc", t_end=2.0)
    assert res.verdict == "diverged" and res.t_diverged < 0.5


@pytest.mark.parametrize("name", ["segbot-hw-theta", "segbot-hw-theta-2", "segbot-hw-theta-3"])
def test_lean_paths_usmc_beats_linear(name):
    """Table 13 paths, Figure 47 vs Table 13 gains, 100 Hz with motors: smaller mean angle error
    and overshoot for USMC (Table 14's ordering)."""
    design = load_design(name)
    usmc, linear = simulate(design, "usmc"), simulate(design, "linear")
    for res in (usmc, linear):  # bounded; "unstable" exactly where the 100 Hz loop's spectral radius exceeds 1
        assert res.t_diverged is None
        assert res.verdict == ("unstable" if res.metrics["spectral_radius"] > 1 + 1e-9 else "ok")
    assert usmc.metrics["mean_angle_error"] < linear.metrics["mean_angle_error"]
    assert usmc.metrics["overshoot"] <= linear.metrics["overshoot"]
    assert usmc.metrics["phase_lag"] is not None


def test_sampled_control_converges_to_continuous():
    """The exported step at 2 kHz reproduces the continuous loop (segbot-holonomic, 3 s);
    the ZOH error is first order in the sample time.  (The upright loop is unstable sampled at
    500 Hz: spectral radius 1.13, its -1060 rad/s mode beyond Nyquist.)"""
    design = load_design("segbot-holonomic")
    cont = simulate(design, t_end=3.0)
    err = {}
    for rate in (1000.0, 2000.0):
        res = simulate(design, t_end=3.0, rate=rate)
        assert res.verdict == "ok"
        i = np.searchsorted(res.t, 3.0 - 1e-9)
        err[rate] = float(np.max(np.abs(res.x[i, :2] - cont.x[-1, :2])))
    assert err[2000.0] < 0.002 * np.max(np.abs(cont.x[-1, :2]))
    assert err[1000.0] / err[2000.0] == pytest.approx(2.0, rel=0.25)


def test_noise_is_seeded_and_reproducible():
    design = load_design("segbot-holonomic")
    kw = dict(t_end=1.0, rate=100.0, noise={"theta": 1e-3, "theta_dot": 1e-2})
    a = simulate(design, seed=1, **kw)
    b = simulate(design, seed=1, **kw)
    c = simulate(design, seed=2, **kw)
    assert np.array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)


def run(*args):
    return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=300)


def test_simulate_cli_json_csv_and_errors(tmp_path):
    csv = tmp_path / "run.csv"
    result = run("simulate", "rolling-wheel", "--t-end", "2", "--window", "1,2", "--json", "--csv", str(csv))
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert {"design", "controller", "verdict", "t_diverged", "metrics"} <= set(data)
    assert {
        "mean_position_error",
        "max_position_error",
        "max_abs",
        "peak_input",
        "V_final",
        "V_decreasing_fraction",
    } <= set(data["metrics"])
    # the navigation sets the wheels' references from the measured state: no tracking error of 0
    assert "rms_error" not in data["metrics"]
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "psi"] and "X" in header and "X_d" in header
    bad = run("simulate", "rolling-wheel", "--window", "2")
    assert bad.returncode == 2 and "--window" in bad.stderr
    bad = run("simulate", "rolling-wheel", "--controller", "magic")
    assert bad.returncode == 2 and "unknown controller" in bad.stderr
