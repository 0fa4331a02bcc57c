"""Estimation: the eq 118 filter's time constant and bias error (closed form of a first-order
filter), the encoder observer's gain (poles; Kalman against the iterated Riccati recursion) and
its speed-error bound, dead reckoning's drift over the figure-8, [estimation] validation, and the
figure-8 closed through sensors and the compiled usmc_update (slow)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usmc.errors import DesignError
from usmc.synth.design.loader import design_from_dict, load_design
from usmc.synth.estimate.encoder import EncoderObserver, gain_from_poles, kalman_gain
from usmc.synth.estimate.lean import bias_error, filter_function, time_constant
from usmc.synth.estimate.reckon import reckoning_function
from usmc.synth.sim.sensors import SensorModel

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "examples" / "designs" / "segbot-hw-figure8-sensors.toml"
DT = 0.01
COUNT = 2 * math.pi / (420 * 30)


@pytest.fixture(scope="module")
def design():
    return load_design(str(DESIGN))


def run_filter(a, theta0, lean, bias, sigma_g, sigma_a, steps, seed, design):
    """The filter on a body held at a lean, sensors from the sensor model (at rest: f = g (-sin, cos))."""
    sm = SensorModel.build(design, np.zeros(6))
    x = np.zeros(6)
    x[2] = lean
    tv = sm.true_values(x, np.zeros(3), design.model.p_vector())
    rng = np.random.default_rng(seed)
    f = filter_function(a, DT)
    th, out = theta0, []
    for _ in range(steps):
        g = tv["gyro"][0] + bias + sigma_g * rng.standard_normal()
        fx, fz = tv["accel"] + sigma_a * rng.standard_normal(2)
        th = float(f(th, g, fx, fz))
        out.append(th)
    return np.array(out)


def test_filter_converges_with_its_time_constant_and_bias_error(design):
    """e_k = a^k (e_0 - e_inf) + e_inf with e_inf = a dt b / (1 - a) = b tau (a = tau / (tau + dt))."""
    tau, b, lean = 1.0, 0.05, 0.1
    a = tau / (tau + DT)
    steps = 800
    th = run_filter(a, 0.0, lean, b, 0.0, 0.0, steps, 0, design)
    e_inf = bias_error(a, DT, b)
    assert e_inf == pytest.approx(b * tau, rel=1e-12)
    k = np.arange(1, steps + 1)
    closed = a**k * (0.0 - lean - e_inf) + e_inf
    assert np.max(np.abs((th - lean) - closed)) < 1e-12
    # with noise (seeded): the fitted decay of the mean error is the time constant -dt / ln a
    runs = np.mean([run_filter(a, 0.0, lean, b, 0.01, 0.2, steps, s, design) for s in range(8)], axis=0)
    dev = np.abs(runs - lean - e_inf)
    t = k * DT
    use = t < 1.5  # 1.5 time constants: the decay well above the noise
    slope = np.polyfit(t[use], np.log(dev[use]), 1)[0]
    assert -1.0 / slope == pytest.approx(time_constant(a, DT), rel=0.03)
    assert time_constant(a, DT) == pytest.approx(1.005, abs=1e-3)


def test_observer_gain_from_poles_places_them():
    for p1, p2 in ((0.5, 0.5), (0.2, 0.8), (0.0, 0.9)):
        obs = EncoderObserver(gain_from_poles(p1, p2, DT), DT, COUNT)
        assert np.sort(obs.poles().real) == pytest.approx([p1, p2], abs=1e-7)
        assert np.max(np.abs(obs.poles().imag)) < 1e-7


def test_kalman_gain_is_the_riccati_recursion_fixed_point():
    sigma_a, sigma_y = 2.0, COUNT / math.sqrt(12)
    A = np.array([[1.0, DT], [0.0, 1.0]])
    G = np.array([[DT * DT / 2], [DT]])
    Q, R, C = sigma_a**2 * G @ G.T, sigma_y**2, np.array([[1.0, 0.0]])
    P = np.eye(2)
    for _ in range(20000):  # prior covariance of the Kalman filter, iterated to its fixed point
        K = P @ C.T / (C @ P @ C.T + R)
        P = A @ (P - K @ C @ P) @ A.T + Q
    K = (P @ C.T / (C @ P @ C.T + R)).ravel()
    assert kalman_gain(sigma_a, sigma_y, DT) == pytest.approx(K, rel=1e-9)


def test_observer_speed_error_is_within_its_bound(design):
    """A wheel at speed w(t) = W sin(2 pi f t) through a floor quantiser: the speed error stays
    below the designed bound for a_max = 2 pi f W, and the bound is not loose by more than 3x."""
    obs = EncoderObserver.from_spec(design.estimation, DT)
    fn = obs.function()
    W, freq = 5.0, 0.5
    a_max = 2 * math.pi * freq * W
    t = np.arange(0, 20, DT)
    angle = W / (2 * math.pi * freq) * (1 - np.cos(2 * math.pi * freq * t))
    speed = W * np.sin(2 * math.pi * freq * t)
    y = np.floor(angle / COUNT) * COUNT
    x = np.array([0.0, 0.0])
    err = []
    for k in range(1, len(t)):
        x = np.array(fn(x, y[k])).ravel()
        err.append(x[1] - speed[k])
    bound = obs.speed_error_bound(a_max)
    worst = float(np.max(np.abs(err)))
    assert worst <= bound
    assert worst > bound / 3, worst
    assert bound == pytest.approx(0.376, abs=0.002)  # rad/s: the example design's observer at 15.7 rad/s^2


def test_dead_reckoning_drift_over_the_figure8(design):
    """The midpoint rule on the true wheel angles at 100 Hz and 50 Hz against CVODES's X, Y over the
    two laps of the exact-state run: drift under 1 mm at 100 Hz, second order (ratio about 4)."""
    from usmc.synth.run import simulate

    res = simulate(design)
    assert res.verdict == "ok"
    reck = reckoning_function(design.model, "phi")
    p = design.model.p_vector()
    drifts = []
    for every in (1, 2):
        Q, E = res.x[::every, :3], res.qe[::every]
        qe = E[0].copy()
        for k in range(1, len(Q)):
            qe = np.array(reck(Q[k - 1], Q[k], qe, p)[0]).ravel()
        drifts.append(float(np.linalg.norm(qe - E[-1])))
    assert drifts[0] < 1e-3
    assert 3.0 < drifts[1] / drifts[0] < 5.0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"lean": "x"}, "estimation.lean: model 'segbot-hw' has no coordinate 'x'"),
        ({"a": 1.5, "tau": None}, "estimation.a: is 1.5 (expected 0 < a < 1)"),
        ({"a": 0.9}, "estimation.tau: is given with a (expected a or tau, not both)"),
        ({"encoders": ["psi_r"]}, "estimation.encoders: leaves psi_l unmeasured"),
        (
            {"poles": [0.5, 1.2], "acceleration_noise": None},
            "estimation.poles: are [0.5, 1.2] (expected each in [0, 1))",
        ),
        ({"relative_to": "psi_r"}, "estimation.relative_to: is 'psi_r' (expected the lean coordinate"),
        ({"counts_per_rev": -4}, "estimation.counts_per_rev: is -4 (expected a positive number)"),
        ({"speed": 1}, "estimation.speed: unknown key"),
    ],
)
def test_estimation_table_is_validated(design, edit, message):
    data = design.to_dict()
    data["estimation"].update(edit)
    data["estimation"] = {k: v for k, v in data["estimation"].items() if v is not None}
    with pytest.raises(DesignError, match="^" + re.escape("<design>: " + message)):
        design_from_dict(data)


def test_estimation_round_trips(design):
    again = design_from_dict(design.to_dict())
    assert again == design and again.estimation == design.estimation
    assert design.estimation.weight(DT) == pytest.approx(1.0 / 1.01, rel=1e-15)


@pytest.mark.slow
def test_figure8_through_sensors_and_c_update_is_bounded():
    """The SIL example (C usmc_update through a pipe) over the two laps: bounded, second-lap error
    within 5 cm (the exact-state run: 1.6 cm), lean within 0.2 rad, drift under 1 cm."""
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "loop" / "sil.py"), "--c", "--exact", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    import json

    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["verdict"] == "ok"
    lap2, exact2 = out["position_error_laps"][1], out["exact_position_error_laps"][1]
    assert exact2 < lap2 < 0.05
    assert out["max_abs_theta"] < 0.2
    assert out["estimation"]["drift"]["final"] < 0.01
