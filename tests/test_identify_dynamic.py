"""Identification of time series against an independent simulator: the cart-pole's equations of
motion written here by hand (not usmc's derivation) and integrated by scipy's DOP853 (not usmc's
integrator), with known parameters.  Input holds, estimated initial states, multiple shooting of
closed-loop data of the upright (unstable) pendulum, coverage of the 95 % intervals, verdicts."""

import json
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.linalg import solve_continuous_are
from typer.testing import CliRunner

from usmc.cli import app
from usmc.models import get_model
from usmc.synth.identify import FitSpec, identify, read_csv
from usmc.synth.identify.hold import hold_coefficients
from usmc.synth.identify.stats import ljung_box, noise_level

ROOT = Path(__file__).resolve().parents[1]
#: The built-in cart-pole's parameters (thesis Table 1); the data use m_p = 1.2, J = 0.25.
BASE = dict(Mm=5.0, m_p=1.0, l=0.7, J=0.2, g=9.81)
TRUE = dict(m_p=1.2, J=0.25)
runner = CliRunner()


def rhs(x, F, p, b=0.0):
    """Lagrange's equations of T = Mm xd^2/2 - (m_p l/2) cos(th) xd thd + J thd^2/2, V = (m_p g l/2) cos(th),
    force F on the cart and a viscous torque -b thd on the pendulum (which the model lacks)."""
    a = 0.5 * p["m_p"] * p["l"]
    _, th, xd, thd = x
    M = np.array([[p["Mm"], -a * np.cos(th)], [-a * np.cos(th), p["J"]]])
    qdd = np.linalg.solve(M, [F - a * np.sin(th) * thd**2, a * p["g"] * np.sin(th) - b * thd])
    return np.array([xd, thd, qdd[0], qdd[1]])


def swing(t, x0, force, b=0.0, p=None):
    """States at the sample times with the force a continuous function of time."""
    p = p or {**BASE, **TRUE}
    sol = solve_ivp(
        lambda s, x: rhs(x, force(s), p, b), (t[0], t[-1]), x0, t_eval=t, method="DOP853", rtol=1e-12, atol=1e-12
    )
    return sol.y


def write_log(path: Path, t, force, x, theta, comments=()):
    lines = [f"# {c}" for c in comments] + ["t,F,x,theta"]
    lines += [f"{a!r},{b!r},{c!r},{d!r}" for a, b, c, d in zip(t.tolist(), force.tolist(), x.tolist(), theta.tolist())]
    path.write_text("\n".join(lines) + "\n")
    return path


def hanging_log(path, seed=None, noise=0.0, t_end=2.0, rate=100.0, x0=(0.1, math.pi - 0.5, 0.0, 0.3), b=0.0):
    """A swing about the hanging position under F = 6 sin 7t, sampled (optionally with white noise)."""
    t = np.arange(0.0, t_end + 0.5 / rate, 1.0 / rate)
    force = lambda s: 6.0 * np.sin(7.0 * s)  # noqa: E731
    X = swing(t, list(x0), force, b=b)
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, noise, (2, t.size)) if noise else np.zeros((2, t.size))
    return write_log(path, t, force(t), X[0] + e[0], X[1] + e[1]), X


# ----------------------------------------------------------------------------- input holds


def test_hold_coefficients_follow_their_rule():
    """Cubic: scipy's not-a-knot spline at interior points; linear: the chord; zoh: the left sample."""
    t = np.array([0.0, 0.1, 0.25, 0.3, 0.5, 0.6])
    U = np.vstack([np.sin(3 * t), np.cos(2 * t)])
    s = np.array([0.3, 0.7])
    for name in ("zoh", "linear", "cubic"):
        c = hold_coefficients(t, U, name)
        for k in range(t.size - 1):
            h = t[k + 1] - t[k]
            for frac in s:
                u = sum(c[i, :, k] * (frac * h) ** i for i in range(4))
                if name == "cubic":
                    expected = CubicSpline(t, U, axis=1)(t[k] + frac * h)
                elif name == "linear":
                    expected = U[:, k] + frac * (U[:, k + 1] - U[:, k])
                else:
                    expected = U[:, k]
                np.testing.assert_allclose(u, expected, rtol=0, atol=1e-13)


def test_noise_free_smooth_input_recovers_parameters_with_the_right_hold(tmp_path):
    """F = 6 sin 7t logged at 100 Hz, no noise: the cubic hold recovers m_p, J and the initial state
    to 1e-4 relative (in fact ~1e-10); the zero-order hold of the same log is biased a hundred times
    more, its residuals are not white (so its intervals are Newey-West's), and its verdict says the
    fit does not explain the data."""
    path, X = hanging_log(tmp_path / "swing.csv")
    model = get_model("cart-pole")
    log = read_csv(path)
    cubic = identify(model, log, FitSpec(fit=("m_p", "J"), hold="cubic"))
    assert cubic.ok and cubic.method == "single shooting"
    for name, value in TRUE.items():
        assert cubic.estimate(name).value == pytest.approx(value, rel=1e-4)
    initial = {e.name: e for e in cubic.traces[0].initial}
    for i, name in enumerate(("x", "theta", "x_dot", "theta_dot")):
        assert initial[name].source == "estimated"
        assert initial[name].value == pytest.approx(X[i, 0], rel=1e-4, abs=1e-6)
    zoh = identify(model, log, FitSpec(fit=("m_p", "J")))
    assert zoh.traces[0].hold == "zoh" and zoh.traces[0].hold_source == "default"
    for name, value in TRUE.items():
        assert abs(zoh.estimate(name).value - value) > 100 * abs(cubic.estimate(name).value - value)
    assert not zoh.whiteness["white"] and zoh.intervals == "newey-west"
    assert not zoh.ok and "measurement noise" in zoh.verdict


def test_hold_stated_in_the_log(tmp_path):
    path, _ = hanging_log(tmp_path / "swing.csv", t_end=1.0)
    text = path.read_text()
    path.write_text("# input_hold: cubic\n" + text)
    res = identify(get_model("cart-pole"), read_csv(path), FitSpec(fit=("J",), parameters={"m_p": TRUE["m_p"]}))
    assert res.traces[0].hold == "cubic" and res.traces[0].hold_source == "stated in the log"
    assert res.estimate("J").value == pytest.approx(TRUE["J"], rel=1e-4)
    path.write_text("# input_hold: spline\n" + text)
    result = runner.invoke(app, ["identify", "cart-pole", "--data", str(path), "--fit", "J"])
    assert result.exit_code == 2 and "line 1: input_hold 'spline'" in result.stderr


# ----------------------------------------------------------------------------- coverage


@pytest.mark.slow
def test_intervals_cover_the_truth_in_88_to_99_percent_of_50_noise_seeds(tmp_path):
    """White noise (1e-3 m, 1e-3 rad) on 1.5 s at 50 Hz, 50 seeds, m_p and J and the initial state
    estimated: of the 100 intervals of m_p and J, 88 to 99 contain the truth (binomial(100, 0.95):
    95 expected, P(outside 88..99) < 0.01)."""
    t = np.arange(0.0, 1.5 + 1e-9, 0.02)
    force = lambda s: 6.0 * np.sin(7.0 * s)  # noqa: E731
    X = swing(t, [0.1, math.pi - 0.5, 0.0, 0.3], force)
    model = get_model("cart-pole")
    hits = 0
    for seed in range(50):
        e = np.random.default_rng(1000 + seed).normal(0.0, 1e-3, (2, t.size))
        path = write_log(tmp_path / f"s{seed}.csv", t, force(t), X[0] + e[0], X[1] + e[1])
        res = identify(model, read_csv(path), FitSpec(fit=("m_p", "J"), hold="cubic"))
        assert res.converged
        for name, value in TRUE.items():
            lo, hi = res.estimate(name).ci95
            hits += lo < value < hi
    assert 88 <= hits <= 99, hits


# ----------------------------------------------------------------------------- closed loop


def balancing_log(path, t_end=5.0, rate=50.0, noise=1e-3, seed=5):
    """The upright pendulum balanced by a digital state feedback (LQR of the hand linearisation,
    computed by scipy) at ``rate`` with a dither; the command held between samples is logged."""
    p = {**BASE, **TRUE}
    a = 0.5 * p["m_p"] * p["l"]
    Mi = np.linalg.inv([[p["Mm"], -a], [-a, p["J"]]])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, 1] = Mi @ [0.0, a * p["g"]]
    B = np.zeros((4, 1))
    B[2:, 0] = Mi @ [1.0, 0.0]
    K = (B.T @ solve_continuous_are(A, B, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(1))).ravel()
    t = np.arange(0.0, t_end + 0.5 / rate, 1.0 / rate)
    X, U = [np.array([0.0, 0.1, 0.0, 0.0])], []
    for k in range(t.size):
        U.append(float(-K @ X[-1] + 3.0 * np.sin(2.3 * t[k]) + 2.0 * np.sin(5.1 * t[k])))
        if k + 1 < t.size:
            seg = solve_ivp(
                lambda s, x: rhs(x, U[-1], p), (t[k], t[k + 1]), X[-1], method="DOP853", rtol=1e-12, atol=1e-12
            )
            X.append(seg.y[:, -1])
    X = np.array(X).T
    e = np.random.default_rng(seed).normal(0.0, noise, (2, t.size))
    return write_log(path, t, np.array(U), X[0] + e[0], X[1] + e[1]), float(np.max(np.linalg.eigvals(A).real))


@pytest.mark.slow
def test_closed_loop_balancing_log_converges_by_multiple_shooting(tmp_path):
    """The default cuts the log into segments short enough for the unstable mode (about 4.4 /s)
    and recovers m_p and J within their intervals; single shooting of the same log fails, and says so."""
    path, growth = balancing_log(tmp_path / "loop.csv")
    model = get_model("cart-pole")
    log = read_csv(path)
    res = identify(model, log, FitSpec(fit=("m_p", "J")))
    assert res.method == "multiple shooting" and res.converged and res.ok, res.verdict
    assert res.traces[0].segments == math.ceil(growth * 5.0 / math.log(10.0)) or res.traces[0].segments > 5
    for name, value in TRUE.items():
        lo, hi = res.estimate(name).ci95
        assert lo < value < hi, (name, lo, hi)
        assert res.estimate(name).stderr < 0.05 * value
    assert res.sigma == pytest.approx(1e-3, rel=0.15)
    single = identify(model, log, FitSpec(fit=("m_p", "J"), method="single", max_evaluations=40))
    assert not single.ok


# ----------------------------------------------------------------------------- command line


def _json(result):
    return json.loads(result.stdout)


def test_missing_initial_state_is_estimated(tmp_path):
    """No --initial: the state at t = 0 (theta = 2.64, theta_dot = 0.3) is estimated with the parameters
    and reported in the JSON with its interval, not taken as zero."""
    path, X = hanging_log(tmp_path / "swing.csv", seed=3, noise=1e-3, t_end=1.5, rate=50.0)
    result = runner.invoke(
        app, ["identify", "cart-pole", "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic", "--json"]
    )
    assert result.exit_code == 0, result.output
    data = _json(result)
    assert data["verdict"] == "ok" and data["input_hold"][str(path)] == "cubic"
    states = data["initial"][0]["states"]
    for i, name in enumerate(("x", "theta", "x_dot", "theta_dot")):
        e = states[name]
        assert e["source"] == "estimated"
        assert e["ci95"][0] < X[i, 0] < e["ci95"][1], (name, e, X[i, 0])
    assert states["theta"]["value"] == pytest.approx(math.pi - 0.5, abs=5e-3)
    assert {"initial", "residual_whiteness", "verdict"} <= set(data)
    assert data["residual_whiteness"]["test"] == "ljung-box"


def test_given_initial_state_is_used(tmp_path):
    path, X = hanging_log(tmp_path / "swing.csv", t_end=1.0, rate=50.0)
    result = runner.invoke(
        app,
        ["identify", "cart-pole", "--data", str(path), "--fit", "J", "--input-hold", "cubic", "--json",
         "--param", "m_p=1.2", "--initial", f"x=0.1,theta={math.pi - 0.5!r},x_dot=0,theta_dot=0.3"],
    )  # fmt: skip
    data = _json(result)
    assert all(e["source"] == "given" for e in data["initial"][0]["states"].values())
    assert data["parameters"]["J"]["value"] == pytest.approx(TRUE["J"], rel=1e-5)
    assert data["dof"] == 2 * X.shape[1] - 1


def test_fit_that_cannot_explain_the_data_exits_4(tmp_path):
    """The pendulum of the data has viscous friction (b = 0.05 N m s) that the model lacks: exit 4
    and one line on stderr saying the residual is far above the measurement noise."""
    path, _ = hanging_log(tmp_path / "damped.csv", seed=1, noise=1e-4, t_end=3.0, rate=50.0, b=0.05)
    result = runner.invoke(
        app, ["identify", "cart-pole", "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic"]
    )
    assert result.exit_code == 4, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("usmc: identify:")]
    assert len(lines) == 1 and "times the measurement noise" in lines[0]
    assert "Traceback" not in result.stderr


def test_parameter_at_its_bound_exits_4(tmp_path):
    path, _ = hanging_log(tmp_path / "swing.csv", t_end=1.0, rate=50.0)
    args = ["identify", "cart-pole", "--data", str(path), "--fit", "J", "--input-hold", "cubic"]
    result = runner.invoke(app, [*args, "--bounds", "J=0.1:0.2", "--guess", "J=0.15", "--json"])
    assert result.exit_code == 4
    assert _json(result)["verdict"].startswith("J is at its bound 0.2")


def test_several_logs_share_the_parameters(tmp_path):
    """Two swings from different states: one fit, one initial state each, and the joint standard error
    of J combines the two (1/se^2 = 1/se_1^2 + 1/se_2^2, within 20 %)."""
    a, Xa = hanging_log(tmp_path / "a.csv", seed=11, noise=1e-3, t_end=1.5, rate=50.0)
    b, Xb = hanging_log(tmp_path / "b.csv", seed=12, noise=1e-3, t_end=1.5, rate=50.0, x0=(0.0, math.pi + 0.3, 0.2, 0))
    model = get_model("cart-pole")
    spec = FitSpec(fit=("J",), parameters={"m_p": TRUE["m_p"]}, hold="cubic")
    both = identify(model, [read_csv(a), read_csv(b)], spec)
    one, two = (identify(model, read_csv(p), spec) for p in (a, b))
    assert both.ok and len(both.traces) == 2 and both.rows == Xa.shape[1] + Xb.shape[1]
    lo, hi = both.estimate("J").ci95
    assert lo < TRUE["J"] < hi
    combined = 1.0 / math.sqrt(one.estimate("J").stderr ** -2 + two.estimate("J").stderr ** -2)
    assert both.estimate("J").stderr == pytest.approx(combined, rel=0.2)
    for tr, X in zip(both.traces, (Xa, Xb)):
        theta0 = next(e for e in tr.initial if e.name == "theta")
        assert theta0.ci95[0] < X[1, 0] < theta0.ci95[1]


def test_toml_writes_into_a_model_files_parameters(tmp_path):
    """--toml on an existing model file sets the fitted values in its [parameters], keeps its comments,
    and the file still loads as a model with the new values."""
    model_file = tmp_path / "cart-pole.toml"
    shutil.copy(ROOT / "examples" / "models" / "cart-pole.toml", model_file)
    path, _ = hanging_log(tmp_path / "swing.csv", seed=2, noise=1e-3, t_end=1.5, rate=50.0)
    png = tmp_path / "fit.png"
    result = runner.invoke(
        app,
        ["identify", str(model_file), "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic",
         "--toml", str(model_file), "--plot", str(png), "--json"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    fitted = _json(result)["parameters"]
    text = model_file.read_text()
    assert "# cart, wheels and pendulum together" in text and "[energy]" in text
    assert text.startswith("# The built-in cart-pole")
    table = tomllib.loads(text)["parameters"]
    assert table["J"] == pytest.approx(fitted["J"]["value"], rel=1e-11)
    assert table["Mm"] == 5.0
    assert get_model(str(model_file)).defaults["m_p"] == pytest.approx(fitted["m_p"]["value"], rel=1e-11)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------- statistics


def test_ljung_box_rejects_correlated_residuals_only():
    """White noise: about 5 % of 400 seeds rejected at 5 % (2 to 9 %); AR(1) with 0.7: all rejected."""
    rejected = sum(ljung_box(np.random.default_rng(s).normal(size=200))[0] < 0.05 for s in range(400))
    assert 8 <= rejected <= 36
    e = np.random.default_rng(0).normal(size=400)
    ar = np.zeros_like(e)
    for k in range(1, e.size):
        ar[k] = 0.7 * ar[k - 1] + e[k]
    assert ljung_box(ar)[0] < 1e-10


def test_noise_level_from_the_data_alone():
    """A smooth signal plus white noise of 0.01 on uneven samples: the estimate within 10 %."""
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.005, 0.015, 2000))
    y = np.sin(2 * t) + rng.normal(0.0, 0.01, t.size)
    assert noise_level(t, y) == pytest.approx(0.01, rel=0.1)


# ----------------------------------------------------------------------------- the documented examples


@pytest.mark.slow
def test_documented_pendulum_examples(tmp_path):
    """The numbers docs/identify.md gives for the logs of examples/data/make_cart_pole_logs.py."""
    swing_log, loop_log = (
        str(ROOT / "examples" / "data" / n) for n in ("cart_pole_swing.csv", "cart_pole_balancing.csv")
    )
    swing_ = _json(runner.invoke(app, ["identify", "cart-pole", "--data", swing_log, "--fit", "m_p,J", "--json"]))
    assert swing_["verdict"] == "ok" and swing_["method"] == "single shooting"
    assert swing_["input_hold_source"][swing_log] == "stated in the log"
    assert swing_["parameters"]["m_p"]["value"] == pytest.approx(1.20006, abs=1e-5)
    assert swing_["parameters"]["J"]["value"] == pytest.approx(0.249961, abs=1e-6)
    result = runner.invoke(app, ["identify", "cart-pole", "--data", loop_log, "--fit", "m_p,J", "--json"])
    loop = _json(result)
    assert result.exit_code == 0 and loop["segments"][loop_log] == 10 and loop["method"] == "multiple shooting"
    assert loop["parameters"]["m_p"]["value"] == pytest.approx(1.20268, abs=1e-5)
    assert loop["parameters"]["J"]["value"] == pytest.approx(0.251036, abs=1e-6)
    for name, value in TRUE.items():
        assert loop["parameters"][name]["ci95"][0] < value < loop["parameters"][name]["ci95"][1]
    single = runner.invoke(app, ["identify", "cart-pole", "--data", loop_log, "--fit", "m_p,J", "--method", "single"])
    assert (
        single.exit_code == 4
        and "usmc: identify: the model's replay diverges from the data at t = 0.78 s" in single.stderr
    )


# ----------------------------------------------------------------------------- bad options

BAD_OPTIONS = {
    "hold": (["--input-hold", "spline"], "--input-hold: 'spline'"),
    "method": (["--method", "shooting"], "--method: 'shooting'"),
    "initial": (["--initial", "phi=1"], "initial: 'phi' is not a state of model 'cart-pole'"),
    "segments": (["--segments", "3", "--method", "single"], "--segments: 3 segments with --method single"),
}


@pytest.mark.parametrize("case", sorted(BAD_OPTIONS))
def test_bad_options_exit_2_with_one_line(tmp_path, case):
    path, _ = hanging_log(tmp_path / "swing.csv", t_end=0.2, rate=50.0)
    extra, expected = BAD_OPTIONS[case]
    result = runner.invoke(app, ["identify", "cart-pole", "--data", str(path), "--fit", "J", *extra])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines


def test_initial_from_the_data_fixes_the_measured_states(tmp_path):
    """--initial data: x and theta from the first row, the rates estimated."""
    path, X = hanging_log(tmp_path / "swing.csv", t_end=1.0, rate=50.0)
    args = ["identify", "cart-pole", "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic"]
    result = runner.invoke(app, [*args, "--initial", "data", "--json"])
    states = _json(result)["initial"][0]["states"]
    assert states["x"] == {"value": X[0, 0], "stderr": None, "ci95": None, "source": "data"}
    assert states["theta"]["source"] == "data" and states["theta"]["value"] == X[1, 0]
    assert states["theta_dot"]["source"] == "estimated"
    assert states["theta_dot"]["value"] == pytest.approx(0.3, abs=1e-6)


def test_toml_writes_into_a_design_files_parameters(tmp_path):
    """A design file without [parameters] gets the table; it still loads, with the fitted plant values."""
    from usmc.synth.design import load_design

    design = tmp_path / "lqr.toml"
    shutil.copy(ROOT / "examples" / "designs" / "cart-pole-lqr.toml", design)
    path, _ = hanging_log(tmp_path / "swing.csv", seed=2, noise=1e-3, t_end=1.0, rate=50.0)
    args = ["identify", "cart-pole", "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic"]
    result = runner.invoke(app, [*args, "--toml", str(design), "--json"])
    assert result.exit_code == 0, result.output
    fitted = _json(result)["parameters"]
    assert "[gains]" in design.read_text() and "# LQR match" in design.read_text()
    loaded = load_design(str(design))
    assert loaded.model.defaults["J"] == pytest.approx(fitted["J"]["value"], rel=1e-11)


def test_multiple_shooting_of_a_stable_log_has_the_single_shooting_optimum(tmp_path):
    """--segments 4 on a swing: at the solution the segments join, so the estimates and their
    standard errors are single shooting's (to 1e-6), with the constraints taking the extra unknowns."""
    path, _ = hanging_log(tmp_path / "swing.csv", seed=8, noise=1e-3, t_end=1.5, rate=50.0)
    args = ["identify", "cart-pole", "--data", str(path), "--fit", "m_p,J", "--input-hold", "cubic", "--json"]
    single, multiple = (_json(runner.invoke(app, [*args, *extra])) for extra in ([], ["--segments", "4"]))
    assert single["method"] == "single shooting" and multiple["method"] == "multiple shooting"
    assert multiple["segments"][str(path)] == 4 and multiple["dof"] == single["dof"]
    for name in ("m_p", "J"):
        assert multiple["parameters"][name]["value"] == pytest.approx(single["parameters"][name]["value"], rel=1e-6)
        assert multiple["parameters"][name]["stderr"] == pytest.approx(single["parameters"][name]["stderr"], rel=1e-4)


def test_toml_target_that_is_not_toml_exits_2_before_fitting(tmp_path):
    target = tmp_path / "notes.toml"
    target.write_text("this is = = not toml\n")
    path, _ = hanging_log(tmp_path / "swing.csv", t_end=0.2, rate=50.0)
    result = runner.invoke(app, ["identify", "cart-pole", "--data", str(path), "--fit", "J", "--toml", str(target)])
    assert result.exit_code == 2 and f"{target}: not a TOML file" in result.stderr
    assert target.read_text() == "this is = = not toml\n"
