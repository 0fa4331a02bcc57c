"""The USMC law, systematic underactuation and gain matching against the thesis's numbers.

Sign convention (docs/design-file.md): u = -K (x - x_d), so the thesis's printed gains appear negated.
"""

import json
import subprocess
import sys
from dataclasses import replace
from fractions import Fraction as F

import casadi as ca
import numpy as np
import pytest

from usmc.errors import DesignError
from usmc.models import Model, Symbols, get_model
from usmc.models.dynamics import Dynamics
from usmc.models.verify import verify
from usmc.synth.design.loader import builtin_designs, design_from_dict, load_design
from usmc.synth.gains.match import linearized_gain_function
from usmc.synth.law.usmc import build_law, pack_gains
from usmc.synth.pipeline import synthesize


def run(*args):
    return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=300)


def test_segbot_holonomic_table4_reproduces_eq62():
    res = synthesize(load_design("segbot-holonomic"))
    K = res.K_linearized.ravel()
    # Eq 62 prints [18.70 216.14 6.21 43.04] for psi, theta, psi_dot, theta_dot (tau = +K x);
    # the first entry is 18.705 truncated.
    assert K == pytest.approx(-np.array([18.705, 216.14, 6.21, 43.04]), abs=0.01)
    assert res.exact is None and res.residual is None  # explicit gains: nothing matched


def table8_exact():
    """Kd, Lambda of the Appendix B Maple solve (exact fractions, Table 8 rounds them)."""
    K21 = F(351209591627353, 267187500000000)
    K12 = F(1272431544212098103689189691, 466300234250760937500000000)
    K31 = F(10)
    K32 = F(6500667934273246653191, 415579857893660625000)
    lam = lambda k3, k2: (
        -F(527343750000, 2054486239) * k3 + F(318777890625000, 260919752353) + F(267187500000000, 260919752353) * k2
    )
    Kd = [
        [F(616482613778897, 267187500000000), K12, 0],
        [K21, F(1735390598695082009708279059, 466300234250760937500000000), 0],
        [K31, K32, F(335202, 15875)],
    ]
    Lambda = [lam(K31, K21), lam(K32, K12), F(34646867, 5363232)]
    return np.array(Lambda, dtype=float), np.array(Kd, dtype=float)


def test_segbot_table8_reproduces_last_eight_gains_of_eq98():
    Lambda, Kd = table8_exact()
    assert Lambda == pytest.approx([1.0, 1.0, 6.46], abs=0.005)
    design = load_design("segbot")
    assert np.allclose(design.Kd, Kd, atol=1e-12) and np.allclose(design.Lambda, Lambda, atol=1e-12)
    res = synthesize(design)
    K = res.K_linearized
    cols = [res.design.model.state.index(c) for c in ("theta", "psi_r_dot", "psi_l_dot", "theta_dot")]
    eq98 = np.array([[32.92, 0.16, 1.16, 5.04], [32.92, 1.16, 0.16, 5.04]])
    assert np.allclose(K[:, cols], -eq98, atol=0.011)
    # The Maple solve targeted 32.91 exactly:
    assert K[0, cols[0]] == pytest.approx(-32.91, abs=1e-6)


def test_segbot_matched_to_lqr_eq97():
    res = synthesize(load_design("segbot-matched"))
    assert res.exact and res.residual < 1e-8
    assert np.all(res.sym_Kd_eigenvalues > 0)
    assert np.all(np.asarray(res.Lambda) > 0)
    # The target is python-control's LQR with eq 97's Q, R: 32.9176 (printed 32.92).
    assert res.K_lqr[0, 2] == pytest.approx(-32.9176, abs=1e-4)
    usmc = np.sort_complex(res.closed_loop["usmc"])
    lqr_cols = np.sort_complex(res.closed_loop["lqr_matched_columns"])
    assert np.allclose(usmc, lqr_cols, atol=1e-6)
    g = res.gains_json()
    for key in (
        "model",
        "tracked",
        "free",
        "Lambda",
        "Kd",
        "K_lqr",
        "K_linearized",
        "state",
        "columns",
        "residual",
        "exact",
        "sym_Kd_eigenvalues",
        "closed_loop_eigenvalues",
    ):
        assert key in g
    json.dumps(g)


def test_indefinite_explicit_gains_are_accepted_with_a_warning():
    res = synthesize(load_design("segbot-hw"))
    eig = res.sym_Kd_eigenvalues
    assert eig[0] < 0  # eq 125's Kd: sym part indefinite
    assert any("not positive definite" in w for w in res.warnings)
    # Its linearisation is close to the hand-tuned eq 122 it was made from.
    cols = [2, 3, 4, 5]
    eq122 = np.array([[10.27, 0.026, 0.14, 0.19], [10.27, 0.14, 0.026, 0.19]])
    assert np.allclose(res.K_linearized[:, cols], -eq122, atol=0.01)


def test_hw_matched_has_no_exact_pd_solution():
    """Eq 122 as the target with sym(Kd) > 0 enforced: the best fit is reported, not a match."""
    res = synthesize(load_design("segbot-hw-matched"))
    assert not res.exact
    assert res.residual > 1e-3
    assert np.all(res.sym_Kd_eigenvalues > 0)
    assert any("no exact match" in w for w in res.warnings)


def infeasible_design():
    return {
        "model": "cart-pole",
        "control": {"tracked": ["x"], "free": ["theta"]},
        # Only a cart-position gain: the law always feeds back the pendulum (gravity term).
        "match": {"at": {}, "K": [[1.0, 0.0, 0.0, 0.0]], "columns": ["x", "theta", "x_dot", "theta_dot"]},
    }


def test_infeasible_match_is_reported_with_its_residual(tmp_path):
    design = design_from_dict(infeasible_design(), "infeasible.toml")
    res = synthesize(design)
    assert not res.exact
    assert res.residual > 0.1
    import tomllib  # noqa: F401  (the CLI reads TOML; write one)

    path = tmp_path / "infeasible.toml"
    path.write_text(
        'model = "cart-pole"\n[control]\ntracked = ["x"]\nfree = ["theta"]\n'
        '[match]\nK = [[1.0, 0.0, 0.0, 0.0]]\ncolumns = ["x", "theta", "x_dot", "theta_dot"]\n'
    )
    out = tmp_path / "out"
    result = run("synthesize", str(path), "--out", str(out), "--json")
    assert result.returncode == 3
    data = json.loads(result.stdout)
    assert data["exact"] is False and data["residual"] > 0.1
    assert not out.exists()  # an inexact match writes nothing


@pytest.mark.parametrize("name", builtin_designs())
def test_tau_lies_in_range_of_B_along_samples(name, rng):
    design = load_design(name)
    res = synthesize(design)
    law, model = res.law, design.controller_model()
    n, _m = model.n, model.m
    fN = ca.Function("N", [model.symbols.q, model.symbols.p], [law.underactuation.N])
    worst = 0.0
    for _ in range(50):
        x = np.r_[rng.uniform(-0.8, 0.8, n), rng.uniform(-2, 2, n)]
        r = rng.uniform(-1, 1, law.nr)
        z = law.initial_state(x, res.p) + rng.uniform(-0.1, 0.1, law.nz)
        tau = np.array(law.function(x, r, z, res.k, res.p)[1]).ravel()
        if not np.all(np.isfinite(tau)):
            continue  # on the singular surface of the solve
        N = np.array(fN(x[:n], res.p))
        worst = max(worst, float(np.max(np.abs(N.T @ tau))) / max(1.0, float(np.max(np.abs(tau)))))
    assert worst < 1e-9


def test_underactuation_rows_and_levels():
    cp = build_law(get_model("cart-pole"), ["x"], ["theta"])
    assert cp.underactuation.rows == ["1*tau[theta] = 0"]
    assert cp.underactuation.levels == {"theta": "acceleration"}
    sb = build_law(get_model("segbot"), ["psi_r", "psi_l"], ["theta"])
    assert sb.underactuation.rows == ["0.1*tau[psi_r] + 0.1*tau[psi_l] + 1*tau[theta] = 0"]  # eq 95, N = 10
    rw = build_law(get_model("rolling-wheel"), ["psi", "phi"], ["theta"], "integrated")
    assert rw.underactuation.levels == {"theta": "velocity"}  # eq 86: theta_ddot_d absent from row 3
    assert rw.z_names == ["qd:theta"]


def matlab_c_model():
    """The rolling wheel with the skew C of the thesis's Appendix A m-file instead of ours."""
    model = get_model("rolling-wheel")
    sy, d = model.symbols, model.dynamics
    k = sy["m"] * sy["R"] ** 2
    c, sn = ca.cos(sy["theta"]), ca.sin(sy["theta"])
    psid, thd, phid = sy["psi_dot"], sy["theta_dot"], sy["phi_dot"]
    C = ca.SX(3, 3)
    C[0, 1], C[0, 2] = 0.75 * phid * c * k, 1.75 * thd * k * c
    C[1, 0], C[1, 2] = -0.75 * phid * c * k, -0.75 * k * c * psid - 1.25 * phid * c * k * sn
    C[2, 0], C[2, 1] = -thd * k * c / 4, 0.75 * k * c * psid + 1.25 * phid * c * k * sn
    C[2, 2] = 1.25 * thd * k * c * sn
    dyn = Dynamics.from_expressions(d.q, d.q_dot, d.u, d.p, d.M, C, d.G, d.B, d.Cd, d.energy, d.qe_rates)
    return replace(model, dynamics=dyn)


def test_rolling_wheel_denominator_is_eq86_den(rng):
    """With the m-file's C, det d(tau_3)/d(theta_d_dot) is eq 86's Den
    (5/4 phi_dot cos sin m R^2 + Kd32 + 3/4 m R^2 cos psi_dot); with usmc's C it is C32 + Kd32.

    Both C are valid (skew M_dot - 2C, right C q_dot); the choice changes the nonlinear law.
    """
    thesis = matlab_c_model()
    assert verify(thesis).passed  # the m-file's C is a valid skew choice
    ours = get_model("rolling-wheel")
    laws = {
        "thesis": build_law(thesis, ["psi", "phi"], ["theta"], "integrated"),
        "ours": build_law(ours, ["psi", "phi"], ["theta"], "integrated"),
    }
    mass, R, g = ours.p_vector()
    for _ in range(20):
        Kd = rng.uniform(-2, 10, (3, 3))
        k = pack_gains(rng.uniform(0.5, 5, 3), Kd)
        x = np.r_[rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)]
        r, z = rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 1)
        th, psid, phid = x[1], x[3], x[5]
        Den = 1.25 * phid * np.cos(th) * mass * R**2 * np.sin(th) + Kd[2, 1] + 0.75 * mass * R**2 * np.cos(th) * psid
        den = float(laws["thesis"].function(x, r, z, k, ours.p_vector())[5])
        assert den == pytest.approx(Den, rel=1e-10, abs=1e-12)
        C32 = float(np.array(ours.dynamics.functions["C"](x[:3], x[3:], ours.p_vector()))[2, 1])
        den_ours = float(laws["ours"].function(x, r, z, k, ours.p_vector())[5])
        assert den_ours == pytest.approx(C32 + Kd[2, 1], rel=1e-10, abs=1e-12)


def test_rolling_wheel_singular_states_are_reported():
    res = synthesize(load_design("rolling-wheel"))
    states = res.singular["singular_states"]
    assert states, "eq 86's denominator changes sign over the sampled states"
    law = res.law
    for st in states:
        x = np.array([st[s] for s in law.model.state])
        den = float(law.function(x, np.zeros(8), np.zeros(1), res.k, res.p)[5])
        assert abs(den) < 1e-6


def test_free_coordinate_that_cannot_satisfy_the_constraint():
    s = Symbols(["a", "b"], {"m": 1.0}, ["F"])
    T = 0.5 * s["m"] * s["a_dot"] ** 2 + 0.5 * s["m"] * s["b_dot"] ** 2
    model = Model.declare("decoupled", s, T, ca.SX(0), [[1], [0]])
    with pytest.raises(DesignError, match="free coordinate 'a' cannot satisfy N\\^T tau = 0"):
        build_law(model, ["b"], ["a"])


def test_linearised_gain_is_the_jacobian_of_the_law():
    """Finite differences of the law agree with the AD linearisation (1e-6)."""
    design = load_design("cart-pole-x")
    res = synthesize(design)
    law = res.law
    f = lambda x: np.array(law.function(x, np.zeros(4), np.zeros(0), res.k, res.p)[0]).ravel()
    K_fd = np.zeros((1, 4))
    h = 1e-6
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        K_fd[:, i] = -(f(e) - f(-e)) / (2 * h)
    assert np.allclose(K_fd, res.K_linearized, atol=1e-6)
    K = linearized_gain_function(law, np.zeros(4), np.zeros(0), res.p, tuple(design.model.state))(res.k)
    assert np.allclose(np.array(K), res.K_linearized)


@pytest.mark.parametrize(
    "change,message",
    [
        ({"control": {"tracked": ["y"], "free": ["theta"]}}, "has no coordinate 'y'"),
        (
            {"gains": {"Lambda": [0.57, -1.0], "Kd": [[1, 0], [0, 1]]}},
            "gains.Lambda: entry 1 \\(theta\\) is -1 \\(expected positive",
        ),
        ({"gains": {"Lambda": [1, 1], "Kd": [[1, 0, 0], [0, 1, 0]]}}, "gains.Kd: is 2 x 3 \\(expected 2 x 2"),
        (
            {"control": {"tracked": ["x", "theta"], "free": []}},
            "control.tracked: names 2 coordinates \\(expected 1, one per input",
        ),
        ({"control": {"tracked": ["x"]}}, "missing key 'control.free'"),
        ({"match": {"Q": [1, 1, 1, 1]}}, "match: has no target \\(expected K, or Q and R"),
    ],
)
def test_design_errors(change, message):
    data = {
        "model": "cart-pole",
        "control": {"tracked": ["x"], "free": ["theta"]},
        "gains": {"Lambda": [1, 1], "Kd": [[1, 0], [0, 1]]},
    }
    data.update(change)
    with pytest.raises(DesignError, match=message):
        design_from_dict(data, "d.toml")


def test_synthesize_cli_writes_gains_and_errors_leave_nothing(tmp_path):
    out = tmp_path / "seg"
    # 1 kHz: at the default 100 Hz the sampled loop is unstable (spectral radius 9.95)
    result = run("synthesize", "segbot-holonomic", "--out", str(out), "--dt", "0.001")
    assert result.returncode == 0, result.stderr
    data = json.loads((out / "gains.json").read_text())
    assert data["K_linearized"][0][1] == pytest.approx(-216.14, abs=0.01)
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'model = "cart-pole"\n[control]\ntracked = ["x"]\nfree = ["theta"]\n'
        "[gains]\nLambda = [1.0, 0.0]\nKd = [[1.0, 0.0], [0.0, 1.0]]\n"
    )
    out2 = tmp_path / "never"
    result = run("synthesize", str(bad), "--out", str(out2))
    assert result.returncode == 2
    assert "gains.Lambda" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out2.exists()
    assert not any(p.name.startswith(".never") for p in tmp_path.iterdir())
    result = run("synthesize", "segbot-hw", "--out", str(tmp_path / "hw"))
    assert result.returncode == 0
    assert "warning: sym(Kd) is not positive definite" in result.stderr
