"""One design, one answer: the match's pick among exact solutions, one rate, verdicts that agree.

The match picks, among the exact solutions K_lin(k) = K_target, the gains nearest the design's
start (usmc.synth.gains.family).  These tests assert what that criterion fixes: exactness, the
first-order condition (k - k_0) orthogonal to the solution family, local optimality along the
family (checked by moving on it, independently of the method), and the invariance of the pick
to starts, seeds and 1e-13 relative changes of the weights.  No optimiser's pick is pinned.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from usmc.cli import app
from usmc.synth.design.loader import load_design
from usmc.synth.gains.family import residual_function
from usmc.synth.gains.match import MatchOptions, linearized_gain_function
from usmc.synth.law.gain_vector import pack_gains
from usmc.synth.pipeline import synthesize

ROOT = Path(__file__).resolve().parents[1]
USER_DESIGN = str(ROOT / "examples" / "designs" / "cart-pole-sampled.toml")  # Bryson's rule, sampled at 50 Hz
DESIGNS = [
    "segbot-matched",
    pytest.param("segbot-hw-figure8-sampled", marks=pytest.mark.slow),
    USER_DESIGN,
]


def _gains(syn) -> np.ndarray:
    return np.r_[syn.Lambda, syn.Kd.ravel()]


def _scaled(design, factor: float):
    """The design with its LQR weights (Q, R, or Bryson's limits) multiplied by ``factor``."""
    ms = design.match
    if ms.bryson is not None:
        b = {key: [v * factor for v in np.ravel(val)] for key, val in dict(ms.bryson).items()}
        return replace(design, match=replace(ms, bryson=b))
    return replace(design, match=replace(ms, Q=np.asarray(ms.Q) * factor, R=np.asarray(ms.R) * factor))


@pytest.mark.parametrize("name", DESIGNS)
def test_the_pick_is_invariant_to_starts_seed_and_rounding(name):
    design = load_design(name)
    base = _gains(synthesize(design))
    variants = {
        "1 start": synthesize(design, options=MatchOptions(starts=1)),
        "12 starts": synthesize(design, options=MatchOptions(starts=12)),
        "another seed": synthesize(design, options=MatchOptions(starts=12, seed=12345)),
        "weights x (1 + 1e-13)": synthesize(_scaled(design, 1 + 1e-13)),
    }
    for label, syn in variants.items():
        rel = np.max(np.abs(_gains(syn) - base) / np.maximum(1.0, np.abs(base)))
        assert rel <= 1e-6, f"{label}: gains moved by {rel:.3g} relative"


def _problem(syn):
    """(r, J at the gains, k_0) of the synthesis's match, rebuilt from the design (not from the method)."""
    d, law = syn.design, syn.law
    model = law.model
    cols = [model.state.index(c) for c in d.match.columns]
    z0 = law.initial_state(syn.x0, syn.p, d.free_value)
    K = linearized_gain_function(law, syn.x0, z0, syn.p, d.match.columns)
    return residual_function(K, syn.K_lqr, cols), pack_gains(d.Lambda, d.Kd)


@pytest.mark.parametrize("name", ["segbot-matched", USER_DESIGN])
def test_the_pick_is_exact_and_the_nearest_to_the_start(name):
    syn = synthesize(load_design(name))
    assert syn.exact and syn.residual <= 1e-9 * max(1.0, np.max(np.abs(syn.K_lqr)))
    sel = syn.gains_json()["match"]
    assert sel["criterion"] == "nearest_to_start" and sel["start"] == "[gains]"
    rj, k0 = _problem(syn)
    k = _gains(syn)
    J = np.array(rj(k=k)["J"])
    s = np.linalg.svd(J, compute_uv=False)
    rank = int(np.sum(s > 1e-8 * s[0]))
    assert sel["family_dimension"] == len(k) - rank > 0
    # First order: k - k0 has no component along the family's tangent (null space of J) ...
    null = np.linalg.svd(J)[2][rank:].T
    if "admissible" not in sel["route"]:
        assert np.linalg.norm(null.T @ (k - k0)) <= 1e-8 * max(1.0, np.linalg.norm(k - k0))
        # ... and second order: points of the family near k (moved along a tangent, then
        # returned to r = 0 by minimum-norm Newton steps) are no nearer to k0.
        rng = np.random.default_rng(0)
        for _ in range(8):
            p = k + 1e-3 * null @ rng.normal(size=null.shape[1])
            for _ in range(20):
                out = rj(k=p)
                r, Jp = np.array(out["r"]).ravel(), np.array(out["J"])
                p = p - np.linalg.lstsq(Jp, r, rcond=1e-10)[0]
            assert np.max(np.abs(np.array(rj(k=p)["r"]))) <= 1e-10
            assert np.linalg.norm(p - k0) >= np.linalg.norm(k - k0) - 1e-12


def test_the_match_keeps_the_lqr_eigenvalues_on_the_matched_columns():
    syn = synthesize(load_design("segbot-matched"))
    cl = syn.closed_loop
    usmc = np.sort_complex(np.asarray(cl["usmc"]))
    lqr = np.sort_complex(np.asarray(cl["lqr_matched_columns"]))
    np.testing.assert_allclose(usmc, lqr, atol=1e-8)


def _run(*args):
    r = CliRunner().invoke(app, list(args), env={"USMC_PROGRESS": "0"})
    return r.exit_code, r.stdout + (r.stderr if r.stderr_bytes is not None else "")


def _design_at(tmp_path, hz: float) -> str:
    text = (ROOT / "usmc" / "synth" / "design" / "builtin" / "segbot-hw-figure8-sampled.toml").read_text()
    text = text.replace("rate = 100.0", f"rate = {hz!r}")
    # at 250 Hz the fit under rho <= rho_max is a best fit, not an exact match
    text = text.replace("[match]\n", "[match]\naccept_best_fit = true\n")
    path = tmp_path / f"fig8-{hz:g}hz.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
def test_a_250_hz_design_exports_at_250_hz_and_never_exits_0_below_its_stable_rate(tmp_path):
    design = _design_at(tmp_path, 250.0)
    code, text = _run("synthesize", design, "--out", str(tmp_path / "a"))
    assert code == 0, text
    data = json.loads((tmp_path / "a" / "gains.json").read_text())
    assert data["sampled"]["rate"] == 250.0
    assert "#define USMC_DT 0.004 " in (tmp_path / "a" / "controller.h").read_text()
    assert "\nDT = 0.004\n" in (tmp_path / "a" / "controller.py").read_text()
    # 25 Hz is below the loop's slowest stable rate: judged there, unstable, nothing written.
    code, text = _run("synthesize", design, "--dt", "0.04", "--out", str(tmp_path / "b"))
    assert code == 4, text
    assert "judged and exported at 25 Hz" in text
    assert not (tmp_path / "b").exists()


def test_render_all_refuses_a_sample_time_the_loop_was_not_judged_at():
    from usmc.errors import ExportError
    from usmc.synth.export import render_all

    syn = synthesize(load_design("cart-pole-x"))
    assert syn.rate == 100.0
    with pytest.raises(ExportError, match="not the 0.01 s"):
        render_all(syn, dt=0.04)


def test_two_different_rates_in_one_design_are_refused(tmp_path):
    text = Path(USER_DESIGN).read_text().replace("t_end = 10.0", "t_end = 10.0\nrate = 100.0")
    path = tmp_path / "two-rates.toml"
    path.write_text(text)
    code, out = _run("synthesize", str(path), "--out", str(tmp_path / "o"))
    assert code == 2 and "simulation.rate" in out and "one rate" in out
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_simulate_below_the_slowest_stable_rate_is_unstable_and_exits_4():
    code, out = _run("simulate", "segbot-hw-figure8-sampled", "--rate", "30", "--t-end", "3", "--json")
    assert code == 4
    data = json.loads(out[out.index("{") :])
    assert data["verdict"] == "unstable"
    assert data["metrics"]["spectral_radius"] > 1
    code, out = _run("simulate", "segbot-hw-figure8-sampled", "--t-end", "3", "--json")
    assert code == 0 and json.loads(out[out.index("{") :])["verdict"] == "ok"
