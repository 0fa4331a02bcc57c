"""The faster pipeline computes what the slower one did.

- The ZOH discretisation (one block matrix exponential) against a double integrator in closed
  form and, on the built-in designs, against Phi = e^{A dt} with Gamma = int_0^dt e^{A s} ds B
  integrated by Gauss-Legendre quadrature (to 1e-10 relative).
- Mapped (one-call) evaluations equal the per-sample loops they replace, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from usmc.synth.design.loader import builtin_designs, load_design
from usmc.synth.gains.stability import zoh

# --------------------------------------------------------------------------- zoh


@pytest.mark.parametrize("dt", [1e-4, 0.002, 0.01, 1.0, 30.0])
def test_zoh_of_a_double_integrator_in_closed_form(dt):
    Phi, Gam = zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], dt)
    np.testing.assert_allclose(Phi, [[1.0, dt], [0.0, 1.0]], rtol=1e-14, atol=0)
    np.testing.assert_allclose(Gam, [[dt**2 / 2], [dt]], rtol=1e-14, atol=0)


def _design_zoh_matrices():
    from usmc.models.linearise import linearize
    from usmc.synth.gains.lqr import motor_loop
    from usmc.synth.pipeline import controller_rate, loop_operating_point

    out = []
    for name in builtin_designs():
        design = load_design(name)
        at = design.match.at if design.match else {}
        plant = linearize(design.model, loop_operating_point(design, at))
        motor = motor_loop(design, plant.x0)
        A, B = motor.plant(plant.A, plant.B) if motor is not None else (plant.A, plant.B)
        for rate in (controller_rate(design), 500.0, 5.0):
            out.append((f"{name}@{rate:g}", A, B, 1.0 / rate))
    return out


def test_zoh_equals_its_integral_on_the_builtin_designs():
    """Gamma = int_0^dt e^{A s} ds B by 40-point Gauss-Legendre (exact to rounding for these
    dt |A|), Phi = e^{A dt}: the block exponential's two blocks are the two integrals."""
    cases = _design_zoh_matrices()
    assert len(cases) >= 30
    nodes, weights = np.polynomial.legendre.leggauss(40)
    checked = 0
    for label, A, B, dt in cases:
        if dt * np.max(np.abs(np.linalg.eigvals(A))) > 20:  # quadrature of a fast mode: not a fair reference
            continue
        s = 0.5 * dt * (nodes + 1.0)
        ref_gam = sum(w * 0.5 * dt * scipy.linalg.expm(A * si) for w, si in zip(weights, s)) @ B
        Phi, Gam = zoh(A, B, dt)
        np.testing.assert_allclose(Phi, scipy.linalg.expm(A * dt), rtol=0, atol=1e-12 * np.max(np.abs(Phi)))
        assert np.max(np.abs(Gam - ref_gam)) <= 1e-10 * max(np.max(np.abs(ref_gam)), 1e-300), label
        checked += 1
    assert checked >= 20


# --------------------------------------------------------------------------- mapped evaluations


def test_singular_states_mapped_equals_one_call_per_state():
    from usmc.synth.law.state import StateKind
    from usmc.synth.pipeline import singular_states, synthesize

    syn = synthesize(load_design("rolling-wheel"))
    law, k, p = syn.law, syn.k, syn.p
    got = singular_states(law, k, p)
    # The loop it replaces: one call per sampled state, bisections one after the other.
    model = law.model
    rng = np.random.default_rng(11)
    xs = np.c_[rng.uniform(-1.5, 1.5, (400, model.n)), rng.uniform(-3, 3, (400, model.n))]
    r, z = np.zeros(law.nr), np.zeros(law.nz)
    for j in law.state.indices(StateKind.ESTIMATE):
        z[j] = p[model.parameters.index(law.state.entries[j].target)]

    def den(x):
        return float(law.function(x=x, r=r, z=z, k=k, p=p)["den"])

    dens = np.array([den(x) for x in xs])
    assert got["denominator_min_relative"] == float(np.min(np.abs(dens)) / np.median(np.abs(dens)))
    pos, neg = np.where(dens > 0)[0], np.where(dens < 0)[0]
    assert len(got["singular_states"]) == 3
    for (i, j), state in zip(list(zip(pos, neg))[:3], got["singular_states"]):
        a, b, fa = xs[i], xs[j], dens[i]
        for _ in range(60):
            mid = 0.5 * (a + b)
            fm = den(mid)
            if np.sign(fm) == np.sign(fa):
                a, fa = mid, fm
            else:
                b = mid
        assert state == {name: round(float(v), 6) for name, v in zip(model.state, 0.5 * (a + b))}


@pytest.mark.parametrize("name", ["cart-pole", "rolling-wheel"])
def test_verify_pointwise_checks_equal_one_call_per_sample(name):
    from usmc.models import get_model
    from usmc.models.verify import SAMPLES, SEED, _sample_states, check_euler_lagrange, check_mass_matrix

    model = get_model(name)
    p = model.p_vector()
    q, qd, u = _sample_states(model, SAMPLES, np.random.default_rng(SEED))
    fM = model.dynamics.functions["M"]
    worst_eig = min(float(np.linalg.eigvalsh(np.array(fM(qi, p)))[0]) for qi in q)
    assert check_mass_matrix(model, p, q).value == worst_eig
    fdd = model.dynamics.functions["q_ddot"]
    acc = [np.array(fdd(qi, qdi, ui, p)).ravel() for qi, qdi, ui in zip(q, qd, u)]
    got = check_euler_lagrange(model, p, q, qd, u).value
    if model.holonomic:
        from usmc.models.verify import _lagrange_terms

        el = _lagrange_terms(model)
        ratios = []
        for qi, qdi, ai, ui in zip(q, qd, acc, u):
            res, scale = el(qi, qdi, ai, ui, p)
            ratios.append(float(np.max(np.abs(np.array(res)))) / max(float(scale), 1e-12))
    else:
        from usmc.models.verify import _full_constrained

        full, rates = _full_constrained(model), model.dynamics.functions["qe_dot"]
        ratios = []
        for qi, qdi, ai, ui in zip(q, qd, acc, u):
            V = np.r_[qdi, np.array(rates(qi, qdi, p)).ravel()]
            ref = np.array(full(qi, V, ui, p)).ravel()[: model.n]
            ratios.append(float(np.max(np.abs(ai - ref))) / max(float(np.max(np.abs(ref))), 1.0))
    assert got == max(ratios)


# --------------------------------------------------------------------------- the result cache


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("USMC_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("USMC_RESULT_CACHE", raising=False)
    return tmp_path / "results"


def test_verify_from_the_cache_equals_the_computed_figures(cache_dir):
    from usmc.models import get_model
    from usmc.models.verify import verify

    model = get_model("cart-pole")
    computed = verify(model, cache=False)
    first = verify(model)  # computed and stored
    assert len(list(cache_dir.glob("verify-*.json"))) == 1
    second = verify(model)  # read back
    assert first == computed and second == computed  # Check values compare exactly (floats round-trip)
    other = verify(model, parameters={"m_p": 0.3})
    assert other != computed and len(list(cache_dir.glob("verify-*.json"))) == 2


def test_verify_cache_tells_a_changed_model_apart(cache_dir):
    """A model with another C (the transposed one fails Lagrange's equations) is not read as the true one."""
    from dataclasses import replace

    from usmc.models import get_model
    from usmc.models.dynamics import Dynamics
    from usmc.models.verify import verify

    model = get_model("cart-pole")
    assert verify(model).passed
    d = model.dynamics
    dyn = Dynamics.from_expressions(d.q, d.q_dot, d.u, d.p, d.M, d.C.T, d.G, d.B, d.Cd, d.energy, d.qe_rates)
    assert not verify(replace(model, dynamics=dyn)).check("euler_lagrange").passed


def test_a_damaged_cache_entry_is_recomputed(cache_dir):
    from usmc.models import get_model
    from usmc.models.verify import verify

    model = get_model("cart-pole")
    reference = verify(model)
    (entry,) = cache_dir.glob("verify-*.json")
    entry.write_text('{"key": "x", "value": NaN')
    assert verify(model) == reference
    entry.write_text(entry.read_text().replace('"checks"', '"checkz"'))
    assert verify(model) == reference  # another form: computed again


def test_nothing_non_finite_is_stored(cache_dir):
    from usmc.models import memo

    memo.remember("probe", "k1", {"value": float("inf")})
    memo.remember("probe", "k2", {"value": [1.0, 2.0]})
    assert memo.recall("probe", "k1") is None
    assert memo.recall("probe", "k2") == {"value": [1.0, 2.0]}
    assert not list(cache_dir.glob(".*"))  # no temporary files left behind


def test_audit_deepened_equals_two_audits(cache_dir):
    from usmc.models.accessibility import audit

    design = load_design("rolling-wheel")
    model, at = design.model, {}
    shallow = audit(model, at, depth=3, cache=False)
    assert shallow.accessibility_rank < len(shallow.state)  # depth 4 is needed here
    deep = audit(model, at, depth=4, cache=False)
    both = audit(model, at, depth=3, deepen_to=4, cache=False)
    assert both == deep
    assert audit(model, at, depth=3, deepen_to=4) == deep  # computed and stored
    assert audit(model, at, depth=3, deepen_to=4) == deep  # read back
    assert audit(model, {"psi_dot": 2.0}, depth=3, deepen_to=4) != deep
    with pytest.raises(Exception, match="deepen_to"):
        audit(model, at, depth=3, deepen_to=3)
