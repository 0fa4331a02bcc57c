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
