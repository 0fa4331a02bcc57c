"""Every example under examples/ loads; the documented model example matches its hand derivation;
every design example synthesises (docs/model-file.md, docs/design-file.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usmc.models import get_model
from usmc.models.toml_model import load_model_toml
from usmc.models.verify import verify

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted((ROOT / "examples" / "models").glob("*.toml"))
DESIGNS = sorted((ROOT / "examples" / "designs").glob("*.toml"))
TOL = 1e-12


def fn(model, name, *args):
    return np.array(model.dynamics.functions[name](*args), dtype=float)


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.name)
def test_every_model_example_loads_and_verifies(path):
    model = load_model_toml(path)
    report = verify(model, samples=8)
    assert report.passed, [(c.name, c.value, c.tolerance) for c in report.checks if not c.passed]


def test_ball_and_beam_matches_the_hand_derivation(rng):
    """docs/model-file.md: M = diag(7/5 m, J + m r^2), Christoffel C, G = (m g sin a, m g r cos a)."""
    model = load_model_toml(ROOT / "examples" / "models" / "ball-and-beam.toml")
    assert model.coordinates == ("r", "alpha") and model.inputs == ("tau",)
    assert model.units["J"] == "kg m^2"
    par = dict(zip(model.parameters, model.p_vector()))
    m, J, b, g = par["m"], par["J"], par["b"], par["g"]
    for _ in range(5):
        r, a, rd, ad = rng.uniform(-1, 1, 4)
        q, qd = [r, a], [rd, ad]
        p = model.p_vector()
        M = np.array([[7 / 5 * m, 0], [0, J + m * r**2]])
        C = np.array([[0, -m * r * ad], [m * r * ad, m * r * rd]])
        G = np.array([m * g * np.sin(a), m * g * r * np.cos(a)])
        assert np.allclose(fn(model, "M", q, p), M, rtol=0, atol=TOL)
        assert np.allclose(fn(model, "C", q, qd, p), C, rtol=0, atol=TOL)
        assert np.allclose(fn(model, "G", q, p).ravel(), G, rtol=0, atol=TOL)
        assert np.allclose(fn(model, "B", q, p), [[0], [1]], rtol=0, atol=0)
        assert np.allclose(fn(model, "Cd", q, p), [[0, 0], [0, b]], rtol=0, atol=0)


def test_ball_and_beam_numbers_printed_in_the_doc():
    """The state and values quoted in docs/model-file.md (5 significant digits)."""
    from usmc.models.evaluate import dynamics_at

    model = load_model_toml(ROOT / "examples" / "models" / "ball-and-beam.toml")
    d = dynamics_at(model, {"r": 0.3, "alpha": 0.1, "r_dot": 0.5, "alpha_dot": -0.2})
    assert np.allclose(d["M"], [[0.154, 0], [0, 0.0599]], atol=1e-12)
    assert np.allclose(d["C"], [[0, 0.0066], [-0.0066, 0.0165]], atol=1e-12)
    assert np.allclose(d["G"], [0.10773, 0.32211], atol=5e-6)


def test_acrobot_file_equals_the_builtin(rng):
    """examples/models/acrobot.toml and the library's acrobot: same M, C, G, B at random states."""
    file_model = load_model_toml(ROOT / "examples" / "models" / "acrobot.toml")
    builtin = get_model("acrobot")
    assert file_model.parameters == builtin.parameters
    p = builtin.p_vector()
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        for name, args in (("M", (q, p)), ("C", (q, qd, p)), ("G", (q, p)), ("B", (q, p))):
            assert np.allclose(fn(file_model, name, *args), fn(builtin, name, *args), rtol=0, atol=TOL), name


def test_rolling_wheel_file_equals_the_builtin(rng):
    file_model = load_model_toml(ROOT / "examples" / "models" / "rolling-wheel.toml")
    builtin = get_model("rolling-wheel")
    p = builtin.p_vector()
    for _ in range(3):
        q, qd = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        for name, args in (("M", (q, p)), ("C", (q, qd, p)), ("G", (q, p))):
            assert np.allclose(fn(file_model, name, *args), fn(builtin, name, *args), rtol=0, atol=1e-10), name


def _body(path: Path) -> str:
    """The file without its leading comment lines (what the docs quote)."""
    lines = path.read_text().splitlines(keepends=True)
    while lines and lines[0].startswith("#"):
        lines.pop(0)
    return "".join(lines)


@pytest.mark.parametrize(
    "doc,path",
    [("model-file.md", p) for p in MODELS if p.stem == "ball-and-beam"] + [("design-file.md", p) for p in DESIGNS],
    ids=lambda v: getattr(v, "name", v),
)
def test_the_docs_quote_each_example_file_as_it_is(doc, path):
    assert f"```toml\n{_body(path)}```" in (ROOT / "docs" / doc).read_text()


def test_one_design_example_per_kind():
    from usmc.synth.design import load_design

    designs = {p.stem: load_design(str(p)) for p in DESIGNS}
    kinds = {
        "explicit": [n for n, d in designs.items() if d.match is None and d.adaptive is None and d.navigation is None],
        "match": [n for n, d in designs.items() if d.match is not None],
        "adaptive": [n for n, d in designs.items() if d.adaptive is not None],
        "navigation": [n for n, d in designs.items() if d.navigation is not None],
        "sampled with actuator": [n for n, d in designs.items() if d.actuator is not None and d.simulation.get("rate")],
    }
    assert all(kinds.values()), kinds


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.name)
def test_every_design_example_synthesises(path):
    from usmc.synth.design import load_design
    from usmc.synth.pipeline import synthesize

    design = load_design(str(path))
    syn = synthesize(design)
    n, m = design.model.n, design.model.m
    assert syn.K_linearized.shape == (m, 2 * n) and np.all(np.isfinite(syn.K_linearized))
    assert np.all(syn.Lambda > 0)
    if design.match is not None:
        assert syn.exact, f"residual {syn.residual}"


def test_explicit_example_from_a_model_file_equals_the_builtin_model():
    """examples/designs/cart-pole-explicit.toml names ../models/cart-pole.toml: the same law as the
    built-in cart-pole with the same gains (two declarations agreeing)."""
    from dataclasses import replace

    from usmc.synth.design import load_design
    from usmc.synth.pipeline import synthesize

    from_file = load_design(str(ROOT / "examples" / "designs" / "cart-pole-explicit.toml"))
    assert from_file.model.name == "cart-pole-file"
    builtin = replace(from_file, model=get_model("cart-pole"))
    assert np.allclose(synthesize(from_file).K_linearized, synthesize(builtin).K_linearized, rtol=0, atol=1e-12)


def test_lqr_example_matches_an_independent_lqr():
    """The target is python-control's LQR of the linearisation at theta = 0; the matched law's
    linearised gain equals it (u = -K (x - x_d))."""
    import control

    from usmc.models.linearise import linearize
    from usmc.synth.design import load_design
    from usmc.synth.pipeline import synthesize

    design = load_design(str(ROOT / "examples" / "designs" / "cart-pole-lqr.toml"))
    lin = linearize(get_model("cart-pole"), {"theta": 0.0})
    K, _, _ = control.lqr(lin.A, lin.B, np.diag([1.0, 10.0, 1.0, 1.0]), np.diag([0.1]))
    syn = synthesize(design)
    assert np.allclose(syn.K_lqr, K, rtol=1e-9, atol=1e-9)
    assert syn.exact
    assert np.allclose(syn.K_linearized, K, rtol=1e-5, atol=1e-5)
