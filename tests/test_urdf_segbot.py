"""The two-wheeled balancer URDF with its overlay is the thesis's non-holonomic Segbot.

examples/urdf/balancer.urdf (axle, two wheels, a pitching body) with balancer.usmc.toml (the
axle at (X, Y, R) with heading phi = R (psi_r - psi_l) / W, rolling constraints, motor torques)
must give the built-in ``segbot`` model's reduced dynamics (thesis eq 91-98): M, C, G, B and the
rates of the eliminated X, Y, to 1e-10 at 50 seeded states, at the defaults and at perturbed
parameters (the overlay ties the URDF's wheel inertias and offsets to m_w, R and W).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usmc.models import get_model, load_model

BALANCER = Path(__file__).resolve().parents[1] / "examples" / "urdf" / "balancer.urdf"


@pytest.fixture(scope="module")
def pair():
    return load_model(str(BALANCER)), get_model("segbot")


def _close(a, b, scale: float, what: str) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ref = max(float(np.linalg.norm(b)), scale)
    assert np.linalg.norm(a - b) <= 1e-10 * ref, f"{what}: {np.linalg.norm(a - b):.3g} vs {ref:.3g}"


def test_same_names_and_constraints(pair):
    urdf, segbot = pair
    assert urdf.coordinates == segbot.coordinates
    assert urdf.inputs == segbot.inputs
    assert urdf.eliminated == segbot.eliminated == ("X", "Y")
    assert set(urdf.parameters) == set(segbot.parameters)
    assert urdf.defaults == segbot.defaults
    assert set(urdf.positive) == set(segbot.positive)
    assert urdf.c_choice == segbot.c_choice == "christoffel+skew"


@pytest.mark.parametrize("perturb", [0.0, 0.3])
def test_same_reduced_dynamics(pair, perturb):
    urdf, segbot = pair
    rng = np.random.default_rng(91)
    values = {k: v * (1 + perturb * rng.uniform(-1, 1)) for k, v in segbot.defaults.items()}
    p_s = segbot.p_vector(values)
    p_u = urdf.p_vector(values)
    fu, fs = urdf.dynamics.functions, segbot.dynamics.functions
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-2.0, 2.0, 3)
        Ms = np.array(fs["M"](q=q, p=p_s)["M"])
        scale = np.linalg.norm(Ms) * float(qd @ qd)
        _close(fu["M"](q=q, p=p_u)["M"], Ms, 0.0, "M")
        _close(fu["C"](q=q, q_dot=qd, p=p_u)["C"], fs["C"](q=q, q_dot=qd, p=p_s)["C"], scale, "C")
        _close(fu["G"](q=q, p=p_u)["G"], fs["G"](q=q, p=p_s)["G"], 0.0, "G")
        _close(fu["B"](q=q, p=p_u)["B"], fs["B"](q=q, p=p_s)["B"], 0.0, "B")
        _close(fu["Cd"](q=q, p=p_u)["Cd"], fs["Cd"](q=q, p=p_s)["Cd"], 0.0, "Cd")
        _close(
            fu["qe_dot"](q=q, q_dot=qd, p=p_u)["qe_dot"],
            fs["qe_dot"](q=q, q_dot=qd, p=p_s)["qe_dot"],
            0.0,
            "X_dot, Y_dot",
        )
        e_u = float(fu["energy"](q=q, q_dot=qd, p=p_u)["E"])
        e_s = float(fs["energy"](q=q, q_dot=qd, p=p_s)["E"])
        # The URDF's links sit on the axle at height R: the constant (m_p + 2 m_w) g R the built-in leaves out.
        lift = (values["m_p"] + 2 * values["m_w"]) * values["g"] * values["R"]
        assert abs(e_u - e_s - lift) <= 1e-10 * max(abs(e_s), lift)


def test_overlay_quantities_must_match_the_urdf(tmp_path):
    from usmc.errors import ModelError

    text = (BALANCER.parent / "balancer.usmc.toml").read_text().replace('"psi_l.y" = "W/2"', '"psi_l.y" = "W/3"')
    (tmp_path / "balancer.urdf").write_text(BALANCER.read_text())
    (tmp_path / "balancer.usmc.toml").write_text(text)
    with pytest.raises(
        ModelError,
        match=r"balancer.usmc.toml: quantities.psi_l.y: is 0.05 at the default parameters but the URDF says 0.075",
    ):
        load_model(str(tmp_path / "balancer.urdf"))
