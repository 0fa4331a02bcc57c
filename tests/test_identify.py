"""Parameter identification: known parameters recovered from seeded synthetic data within their
95 % intervals, the thesis's Table 10 motor step, linear fits equal to numpy's lstsq, bad data."""

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from typer.testing import CliRunner

from usmc.cli import app
from usmc.errors import DataError
from usmc.models import get_model
from usmc.synth.identify import FitSpec, dc_motor_model, identify, read_csv, step_response

ROOT = Path(__file__).resolve().parents[1]
STEP = ROOT / "examples" / "data" / "motor_step.csv"
#: Table 10 "From Motor Data" and the step supply; J = 0.00157 is the thesis's result.
MOTOR = dict(K_t=0.594198, K_b=0.594198, R_a=12.35609, V_s=11.94)
BOTH_WHEELS = {"psi_right": "psi", "psi_left": "psi"}


def _csv(path: Path, header, rows) -> Path:
    cell = lambda v: repr(float(v)) if isinstance(v, (float, np.floating)) else str(v)
    lines = [",".join(header)] + [",".join(cell(v) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


# ----------------------------------------------------------------------------- the motor model


def test_simulated_step_equals_closed_form():
    """RK4 through the Lagrangian-derived motor model against psi(t) solved by hand (eq 116 with e^{-b1 t})."""
    data = read_csv(STEP)
    res = identify(dc_motor_model(), data, FitSpec(fit=("J",), parameters=MOTOR, outputs=BOTH_WHEELS))
    closed = step_response(res.abscissa, res.parameters["J"], MOTOR["K_t"], MOTOR["K_b"], MOTOR["R_a"], MOTOR["V_s"])
    np.testing.assert_allclose(res.fitted[:, 0], closed, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.fitted[:, 1], closed, rtol=0, atol=1e-10)
    assert res.integration_error is not None and res.integration_error < 1e-10


def test_thesis_guess_column_is_the_decaying_response():
    """Table 10's "Right Wheel Guess" column (J = 0.00157) is psi with e^{-b1 t}, not eq 116's e^{+b1 t}."""
    t = np.array([0.001, 0.002, 0.003, 0.004, 0.005, 0.007, 0.009, 0.01, 0.012, 0.014, 0.016, 0.018, 0.02, 0.022])
    guess = np.array(
        [
            0.000183429,
            0.00072922,
            0.001630721,
            0.002881402,
            0.004474854,
            0.008665017,
            0.014152248,
            0.017367451,
            0.024712355,
            0.033239569,
            0.042906086,
            0.053670462,
            0.065492762,
            0.078334504,
        ]
    )
    K, Ra, V, J = MOTOR["K_t"], MOTOR["R_a"], MOTOR["V_s"], 0.00157
    decaying = step_response(t, J, K, K, Ra, V)
    np.testing.assert_allclose(decaying, guess, rtol=0.01)  # the printed constants are rounded (see docs)
    b1, b2 = K * K / (Ra * J), K / (J * Ra)
    as_printed = V * (b2 * t / b1 - b2 / b1**2 + b2 / b1**2 * np.exp(b1 * t))
    assert np.all(as_printed / guess > 10)


def _closed_form_fit(t, y):
    """J by least squares on the closed-form response (scipy, no CasADi): value and stderr.

    With b_v = 0, psi = w (t - (1 - e^{-b1 t}) / b1), w = V / K_b, b1 = K_t K_b / (R_a J), so
    dpsi/dJ = -(b1 / J) w ((1 - e^{-b1 t}) / b1^2 - t e^{-b1 t} / b1).
    """
    K, Ra, V = MOTOR["K_t"], MOTOR["R_a"], MOTOR["V_s"]

    def jac(p):
        b1, w = K * K / (Ra * p[0]), V / K
        return (-(b1 / p[0]) * w * (-np.expm1(-b1 * t) / b1**2 - t * np.exp(-b1 * t) / b1))[:, None]

    sol = least_squares(
        lambda p: step_response(t, p[0], K, K, Ra, V) - y,
        [1.5e-3],
        jac=jac,
        x_scale=[1e-3],
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    )
    s2 = 2 * sol.cost / (len(y) - 1)
    return sol.x[0], math.sqrt(s2 / float(jac(sol.x)[:, 0] @ jac(sol.x)[:, 0]))


#: J fitted to the printed rows of Table 10 before the input hold, estimated initial states and
#: multiple shooting existed (both wheels; the right wheel alone): the rows must still give it.
TABLE10_J = 0.0019892426172781323
TABLE10_J_RIGHT = 0.0019756405265232333


def _newey_west_se(jac, resid, length):
    """Newey-West standard error of one parameter, written out: series of ``length`` rows, Bartlett
    weights over L = floor(4 (n/100)^(2/9)) lags, times N / (N - 1)."""
    n_res = resid.size
    lags = int(4 * (length / 100) ** (2 / 9))
    a = float(jac @ jac)
    b = 0.0
    for start in range(0, n_res, length):
        g = jac[start : start + length] * resid[start : start + length]
        for i in range(length):
            for j in range(length):
                if abs(i - j) <= lags:
                    b += (1 - abs(i - j) / (lags + 1)) * g[i] * g[j]
    return math.sqrt(b * n_res / (n_res - 1)) / a


def test_table10_fit_of_J_on_the_printed_rows():
    """The printed rows from rest give today's J to 1e-3 (in fact to rounding); their residuals are
    correlated (the rows lag the model, see the next test), so the interval is Newey-West's, and the
    verdict says the model does not explain the data."""
    data = read_csv(STEP)
    res = identify(dc_motor_model(), data, FitSpec(fit=("J",), parameters=MOTOR, outputs=BOTH_WHEELS))
    est = res.estimate("J")
    t = data.column("t")
    tt, y = np.r_[t, t], np.r_[data.column("psi_right"), data.column("psi_left")]
    J_ref, se_ref = _closed_form_fit(tt, y)
    assert est.value == pytest.approx(TABLE10_J, rel=1e-3)
    assert est.value == pytest.approx(J_ref, rel=1e-8)
    assert res.rows == 15 and res.dof == 29 and res.method == "single shooting"
    assert {e.name: (e.value, e.source) for e in res.traces[0].initial} == {
        "psi": (0.0, "given"),
        "psi_dot": (0.0, "given"),
    }
    assert res.traces[0].hold == "zoh" and res.traces[0].hold_source == "stated in the log"
    assert not res.whiteness["white"] and res.intervals == "newey-west"
    K, Ra, V = MOTOR["K_t"], MOTOR["R_a"], MOTOR["V_s"]
    b1, w = K * K / (Ra * J_ref), V / K
    jac = -(b1 / J_ref) * w * (-np.expm1(-b1 * tt) / b1**2 - tt * np.exp(-b1 * tt) / b1)
    resid = step_response(tt, J_ref, K, K, Ra, V) - y
    assert est.stderr == pytest.approx(_newey_west_se(jac, resid, 15), rel=1e-6)
    assert est.stderr > se_ref  # wider than the Gauss-Newton error that assumes white residuals
    assert not res.ok and "measurement noise" in res.verdict
    lo, hi = est.ci95
    assert not lo <= 0.00157 <= hi  # the thesis's J used rows that are not printed
    right = identify(
        dc_motor_model(),
        data,
        FitSpec(fit=("J",), parameters=MOTOR, outputs={"psi_right": "psi"}, ignore=("psi_left",)),
    )
    J_right, _ = _closed_form_fit(t, data.column("psi_right"))
    assert right.estimate("J").value == pytest.approx(J_right, rel=1e-8)
    assert right.estimate("J").value == pytest.approx(TABLE10_J_RIGHT, rel=1e-3)


def test_table10_misfit_is_a_delay():
    """The printed rows lag the model: with a dead time d fitted too (closed form, scipy), J drops to
    0.00148 and the SSR by a factor of about 40 (docs/identify.md explains the difference with 0.00157)."""
    data = read_csv(STEP)
    t = np.r_[data.column("t"), data.column("t")]
    y = np.r_[data.column("psi_right"), data.column("psi_left")]
    K, Ra, V = MOTOR["K_t"], MOTOR["R_a"], MOTOR["V_s"]
    delayed = least_squares(
        lambda p: step_response(np.clip(t - p[1], 0, None), p[0], K, K, Ra, V) - y, [1.6e-3, 2e-3], x_scale=[1e-3, 1e-3]
    )
    plain = identify(dc_motor_model(), data, FitSpec(fit=("J",), parameters=MOTOR, outputs=BOTH_WHEELS))
    assert delayed.x[0] == pytest.approx(0.00148, abs=1e-5) and delayed.x[1] == pytest.approx(0.0024, abs=1e-4)
    assert plain.residual / (2 * delayed.cost) > 30


# ----------------------------------------------------------------------------- synthetic data


def test_synthetic_step_recovers_J_and_K_b(tmp_path):
    rng = np.random.default_rng(20240611)
    true = dict(J=2.0e-3, K_b=0.55)
    t = np.linspace(0.0, 0.3, 151)
    clean = step_response(t, true["J"], MOTOR["K_t"], true["K_b"], MOTOR["R_a"], MOTOR["V_s"])
    y = clean + rng.normal(0.0, 2e-3, t.size)
    path = _csv(tmp_path / "step.csv", ["t", "D", "psi"], [(float(a), 1, float(b)) for a, b in zip(t, y)])
    spec = FitSpec(
        fit=("J", "K_b"),
        parameters=MOTOR,
        guess=dict(J=1e-3, K_b=0.7),
        bounds=dict(J=(1e-5, 1.0)),
        initial=dict(psi=0.0, psi_dot=0.0),
    )
    res = identify(dc_motor_model(), read_csv(path), spec)
    assert res.converged
    for name, value in true.items():
        lo, hi = res.estimate(name).ci95
        assert lo < value < hi, (name, value, lo, hi)
    # the same estimate by scipy on the closed form (an independent model and derivative)
    ref = least_squares(
        lambda p: step_response(t, p[0], MOTOR["K_t"], p[1], MOTOR["R_a"], MOTOR["V_s"]) - y,
        [1e-3, 0.7],
        x_scale=[1e-3, 0.1],
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    )
    assert res.estimate("J").value == pytest.approx(ref.x[0], rel=1e-7)
    assert res.estimate("K_b").value == pytest.approx(ref.x[1], rel=1e-7)
    assert res.sigma == pytest.approx(2e-3, rel=0.2)


def test_unidentifiable_pair_reports_null_intervals(tmp_path):
    """psi(t) depends on J and R_a only through J R_a: no interval, a reason instead, strict JSON."""
    t = np.linspace(0.0, 0.2, 41)
    y = step_response(t, 2e-3, MOTOR["K_t"], MOTOR["K_b"], MOTOR["R_a"], MOTOR["V_s"])
    path = _csv(tmp_path / "step.csv", ["t", "D", "psi"], [(float(a), 1, float(b)) for a, b in zip(t, y)])
    res = identify(dc_motor_model(), read_csv(path), FitSpec(fit=("J", "R_a"), parameters=MOTOR))
    for name in ("J", "R_a"):
        assert res.estimate(name).stderr is None and res.estimate(name).ci95 is None
        assert "not identifiable" in res.estimate(name).reason
    _strict_json(json.dumps(res.to_dict(), allow_nan=False))


def _static_rows(rng, n=40, R_a=12.0, K_b=0.6, noise=0.05):
    current = rng.uniform(0.05, 0.9, n)
    speed = rng.uniform(0.0, 18.0, n)
    volts = R_a * current + K_b * speed + rng.normal(0.0, noise, n)
    return current, speed, volts


def test_static_motor_equation_equals_lstsq(tmp_path):
    """V = R_a i + K_b psi_dot (eq 112) on static rows: linear least squares, to 1e-9 of numpy."""
    rng = np.random.default_rng(7)
    current, speed, volts = _static_rows(rng)
    path = _csv(tmp_path / "static.csv", ["V", "i", "psi_dot"], list(zip(volts, current, speed)))
    spec = FitSpec(fit=("R_a", "K_b"), outputs={"V": "R_a*i + K_b*psi_dot"})
    res = identify(dc_motor_model(), read_csv(path), spec)
    A = np.column_stack([current, speed])
    coef, ssr, _, _ = np.linalg.lstsq(A, volts, rcond=None)
    cov = ssr[0] / (len(volts) - 2) * np.linalg.inv(A.T @ A)
    assert res.kind == "static" and res.rows == 40 and res.dof == 38
    for i, name in enumerate(("R_a", "K_b")):
        assert res.estimate(name).value == pytest.approx(coef[i], rel=1e-9)
        assert res.estimate(name).stderr == pytest.approx(math.sqrt(cov[i, i]), rel=1e-9)
    assert res.residual == pytest.approx(ssr[0], rel=1e-9)
    lo, hi = res.estimate("R_a").ci95
    assert lo < 12.0 < hi


def test_static_intervals_cover_the_truth_at_95_percent(tmp_path):
    """Over 60 seeded data sets the 95 % interval of R_a holds the true value 50 to 60 times
    (binomial(60, 0.95): 57 expected, P(< 50) < 1e-3)."""
    rng = np.random.default_rng(99)
    hits = 0
    model = dc_motor_model()
    spec = FitSpec(fit=("R_a", "K_b"), outputs={"V": "R_a*i + K_b*psi_dot"})
    for k in range(60):
        current, speed, volts = _static_rows(rng, n=12, noise=0.2)
        path = _csv(tmp_path / f"s{k}.csv", ["V", "i", "psi_dot"], list(zip(volts, current, speed)))
        lo, hi = identify(model, read_csv(path), spec).estimate("R_a").ci95
        hits += lo < 12.0 < hi
    assert 50 <= hits <= 60


def test_library_model_time_series(tmp_path):
    """Any model: the cart-pole's pendulum inertia J from a swing logged at 50 Hz, the force a
    logged input held over each sample interval; data by scipy's adaptive integrator, noise seeded."""
    model = get_model("cart-pole")
    f = model.dynamics.functions["f"]
    p_true = model.p_vector({"J": 0.25})
    t = np.linspace(0.0, 2.0, 101)
    force = 2.0 * np.sin(3.0 * t)
    states = [np.array([0.0, 0.3, 0.0, 0.0])]
    for k in range(t.size - 1):
        seg = solve_ivp(
            lambda _, x: np.array(f(x, force[k], p_true)).ravel(), (t[k], t[k + 1]), states[-1], rtol=1e-11, atol=1e-13
        )
        states.append(seg.y[:, -1])
    theta = np.array(states)[:, 1] + np.random.default_rng(3).normal(0, 1e-3, t.size)
    path = _csv(tmp_path / "swing.csv", ["t", "F", "theta"], list(zip(t.tolist(), force.tolist(), theta.tolist())))
    res = identify(model, read_csv(path), FitSpec(fit=("J",), guess={"J": 0.2}, initial={"theta": 0.3}))
    lo, hi = res.estimate("J").ci95
    assert lo < 0.25 < hi and hi - lo < 0.01
    assert res.sigma == pytest.approx(1e-3, rel=0.25)
    assert res.integration_error < 1e-6


# ----------------------------------------------------------------------------- command line

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, ["identify", *map(str, args)])


BAD = {
    "nan": (["t", "D", "psi"], [(0, 1, 0), (0.1, 1, "nan"), (0.2, 1, 0.3)], "row 2 (line 3), column 'psi'"),
    "time": (["t", "D", "psi"], [(0, 1, 0), (0.2, 1, 0.1), (0.1, 1, 0.3)], "row 3 (line 4), column 't'"),
    "unknown": (["t", "D", "psi", "speed"], [(0, 1, 0, 0), (0.1, 1, 0.1, 1)], "column 'speed'"),
    "few": (["t", "D", "psi"], [(0, 1, 0)], "1 data rows for 2 fitted parameters"),
    "text": (["t", "D", "psi"], [(0, 1, 0), (0.1, 1, "fast")], "row 2 (line 3), column 'psi': 'fast'"),
    "ragged": (["t", "D", "psi"], [(0, 1, 0), (0.1, 1)], "row 2 (line 3): 2 cells"),
    "empty": (None, None, "empty file"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_data_exits_2_with_one_line(tmp_path, case):
    header, rows, expected = BAD[case]
    path = tmp_path / f"{case}.csv"
    if header is None:
        path.write_text("# nothing logged\n\n")
    else:
        _csv(path, header, rows)
    result = _run("dc-motor", "--data", path, "--fit", "J,K_b")
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], lines
    assert "Traceback" not in result.stderr


def test_bad_data_exits_2_as_a_process(tmp_path):
    path = _csv(tmp_path / "log.csv", ["t", "D", "omega"], [(0, 1, 0), (0.1, 1, 2)])
    proc = subprocess.run(
        [sys.executable, "-m", "usmc", "identify", "dc-motor", "--data", str(path), "--fit", "J"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "column 'omega'" in proc.stderr and "Traceback" not in proc.stderr


def test_unknown_fit_parameter_exits_2():
    result = _run("dc-motor", "--data", STEP, "--fit", "L_a", "--model-output", "psi_right=psi,psi_left=psi")
    assert result.exit_code == 2 and "'L_a'" in result.stderr and "Traceback" not in result.stderr


def test_cli_json_toml_and_plot(tmp_path):
    toml_path, png = tmp_path / "J.toml", tmp_path / "fit.png"
    params = ",".join(f"{k}={v}" for k, v in MOTOR.items())
    result = _run(
        "dc-motor",
        "--data",
        STEP,
        "--fit",
        "J",
        "--param",
        params,
        "--model-output",
        "psi_right=psi",
        "--model-output",
        "psi_left=psi",
        "--bounds",
        "J=1e-5:",
        "--json",
        "--toml",
        toml_path,
        "--plot",
        png,
    )
    assert result.exit_code == 4, result.output  # the rows lag the model: the fit says so
    lines = [line for line in result.stderr.splitlines() if line.startswith("usmc: identify:")]
    assert len(lines) == 1 and "measurement noise" in lines[0]
    data = _strict_json(result.stdout)
    assert {"parameters", "residual", "rows", "initial", "residual_whiteness", "verdict"} <= set(data)
    assert data["verdict"] == lines[0].removeprefix("usmc: identify: ")
    assert set(data["parameters"]["J"]) == {"value", "stderr", "ci95"}
    assert data["initial"][0]["states"]["psi"] == {"value": 0.0, "stderr": None, "ci95": None, "source": "given"}
    assert data["rows"] == 15 and data["parameters"]["J"]["value"] == pytest.approx(0.0019892, abs=1e-7)
    snippet = tomllib.loads(toml_path.read_text())
    assert snippet["parameters"]["J"] == pytest.approx(data["parameters"]["J"]["value"], rel=1e-11)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_read_csv_skips_comments_and_blank_lines(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("# source\n\nt, D ,psi\n# mid\n0,1,0\n\n0.5,1,0.25\n")
    data = read_csv(path)
    assert data.columns == ("t", "D", "psi") and data.rows == 2 and data.lines == (5, 7)
    with pytest.raises(DataError, match="named twice"):
        path.write_text("t,psi,psi\n0,1,2\n")
        read_csv(path)
