"""A fully actuated design (free = []): the plain sliding-mode law, matched, simulated, exported.

The two-link arm of examples/models/two-link-arm.toml has a motor at each joint (B = I), so the
law is tau = M q_r_ddot + C q_r_dot + G - Kd s with no underactuation rows (thesis eq 7-9, 37).
Its mass matrix and gravity are written out below by hand (the standard two-link formulas), so
every number here is compared with an independent derivation.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest

from usmc.synth.design.loader import design_from_dict, load_design
from usmc.synth.export import render_all
from usmc.synth.law.controller import step_function
from usmc.synth.pipeline import synthesize
from usmc.synth.sim.runner import simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
DESIGN = EXAMPLES / "designs" / "two-link-arm.toml"
P = dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=0.083, I2=0.083, g=9.81)


def mass_matrix(q):
    c2 = math.cos(q[1])
    m22 = P["I2"] + P["m2"] * P["lc2"] ** 2
    m12 = m22 + P["m2"] * P["l1"] * P["lc2"] * c2
    m11 = P["I1"] + P["m1"] * P["lc1"] ** 2 + P["m2"] * (P["l1"] ** 2 + 2 * P["l1"] * P["lc2"] * c2) + m22
    return np.array([[m11, m12], [m12, m22]])


def gravity(q):
    g2 = P["m2"] * P["g"] * P["lc2"] * math.sin(q[0] + q[1])
    return np.array([(P["m1"] * P["lc1"] + P["m2"] * P["l1"]) * P["g"] * math.sin(q[0]) + g2, g2])


def gravity_jacobian(q):
    a = (P["m1"] * P["lc1"] + P["m2"] * P["l1"]) * P["g"]
    b = P["m2"] * P["g"] * P["lc2"] * math.cos(q[0] + q[1])
    return np.array([[a * math.cos(q[0]) + b, b], [b, b]])


def linearised_gain(lam, Kd, q=(0.0, 0.0)):
    """K of u = -K x for the plain law at (q, 0) tracking q_d = q: [Kd Lambda - dG/dq, M(q) Lambda + Kd]."""
    L = np.diag(lam)
    return np.hstack([Kd @ L - gravity_jacobian(q), mass_matrix(q) @ L + Kd])


@pytest.fixture(scope="module")
def syn():
    return synthesize(load_design(str(DESIGN)))


def test_the_law_is_the_plain_sliding_mode_law(syn):
    law = syn.law
    assert law.free == () and law.underactuation.rows == [] and law.nz == 0
    np.testing.assert_allclose(syn.K_linearized, linearised_gain(syn.Lambda, syn.Kd), rtol=1e-12, atol=1e-12)
    assert syn.gains_json()["operating_point"] == {"q1": 0.0, "q2": 0.0, "q1_dot": 0.0, "q2_dot": 0.0}
    # At rest (q_dot = 0: C = 0) tau = M q_r_ddot + G - Kd s at any configuration and reference.
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-2, 2, 2)
        qd, vd, ad = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        r = np.r_[qd, vd, ad, np.zeros(2)]
        out = law.function(x=np.r_[q, 0.0, 0.0], r=r, z=np.zeros(0), k=syn.k, p=syn.p)
        s = -(vd - syn.Lambda * (q - qd))
        tau = mass_matrix(q) @ (ad + syn.Lambda * vd) + gravity(q) - syn.Kd @ s
        np.testing.assert_allclose(np.array(out["u"]).ravel(), tau, rtol=1e-12, atol=1e-12)
        assert float(out["den"]) == 1.0


def test_a_given_target_is_matched_exactly_and_the_gains_recovered():
    """Matched at q1 = 0.3 (not an equilibrium of the plant: the law holds the arm there)."""
    lam, Kd = np.array([3.0, 4.0]), np.array([[8.0, 1.0], [0.5, 6.0]])
    q_star = (0.3, 0.0)
    data = tomllib.loads(DESIGN.read_text())
    data.pop("gains")
    data["match"] = {"K": linearised_gain(lam, Kd, q_star).tolist(), "starts": 4, "at": {"q1": 0.3}}
    design = design_from_dict(data, "arm-matched", DESIGN.parent, "arm-matched")
    result = synthesize(design)
    assert result.exact and result.residual < 1e-8
    np.testing.assert_allclose(result.Lambda, lam, rtol=1e-6)
    np.testing.assert_allclose(result.Kd, Kd, rtol=1e-6, atol=1e-6)
    point = result.gains_json()["operating_point"]
    assert point == {"q1": 0.3, "q2": 0.0, "q1_dot": 0.0, "q2_dot": 0.0}


def test_the_simulated_lyapunov_function_decays_at_the_guaranteed_rate(syn):
    """M s_dot + (C + Kd) s = 0 for the exact model, so V = 1/2 s^T M s obeys
    V(t) <= V(0) exp(-2 lambda_min(sym Kd) / max lambda_max(M) t)."""
    res = simulate(syn.design, "usmc", synthesis=syn)
    assert res.verdict == "ok"
    kmin = np.linalg.eigvalsh(0.5 * (syn.Kd + syn.Kd.T))[0]
    mmax = max(np.linalg.eigvalsh(mass_matrix([0.0, q2]))[-1] for q2 in np.linspace(-np.pi, np.pi, 73))
    bound = res.V[0] * np.exp(-2 * kmin / mmax * res.t)
    assert res.V[0] > 0.1
    assert np.all(res.V <= bound * (1 + 1e-3) + 1e-9)
    assert res.metrics["rms_error"]["q1"] < 0.05


def _import(path: Path):
    spec = importlib.util.spec_from_file_location("arm_controller", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_exported_controllers_compute_the_law(syn, tmp_path):
    files = render_all(syn, 0.01)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    step = step_function(syn, 0.01)
    py = _import(tmp_path / "controller.py")
    rng = np.random.default_rng(2)
    points = [(rng.uniform(0, 5), np.r_[rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)]) for _ in range(20)]
    for t, x in points:
        u_ref, _, status = step(t, x, np.zeros(0), np.zeros(0), syn.p)
        u_py, _, status_py = py.usmc_step(t, x, [], [], list(syn.p))
        np.testing.assert_allclose(np.asarray(u_py, float), np.array(u_ref).ravel(), rtol=1e-12, atol=1e-12)
        assert int(status_py) == int(float(status)) == 0
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    build = subprocess.run(
        ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "controller.c", "controller_main.c", "-lm"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
