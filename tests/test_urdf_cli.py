"""A URDF is a MODEL on the command line: models (--toml, --overlay), verify, dynamics, linearize, audit."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from usmc import load_model
from usmc.cli import app
from usmc.models.urdf_model import urdf_to_toml

RUNNER = CliRunner()
URDF = Path(__file__).resolve().parents[1] / "examples" / "urdf"


def cli(*args: str):
    result = RUNNER.invoke(app, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def test_dynamics_of_the_pendulum_is_the_closed_form():
    """A rod on a pivot: (I_yy + m l^2) theta_ddot = tau - m g l sin(theta) - b theta_dot."""
    code, out, err = cli("dynamics", URDF / "pendulum.urdf", "--at", "theta=0.7,theta_dot=-1.3,tau_theta=0.4", "--json")
    assert code == 0, err
    data = json.loads(out)
    m, l, Iyy, b, g = 0.5, 0.4, 0.0267, 0.02, 9.81
    expected = (0.4 - m * g * l * math.sin(0.7) - b * -1.3) / (Iyy + m * l**2)
    assert data["coordinates"] == ["theta"]
    assert abs(data["q_ddot"][0] - expected) <= 1e-12 * abs(expected)


def test_verify_linearize_audit_accept_a_urdf():
    for args in (
        ("verify", URDF / "furuta.urdf"),
        ("linearize", URDF / "furuta.urdf", "--at", "beta=0"),
        ("audit", URDF / "acrobot.urdf"),
        ("verify", URDF / "balancer.urdf"),
    ):
        code, out, err = cli(*args, "--json")
        assert code == 0, (args, err)
    data = json.loads(cli("linearize", URDF / "cart-pole.urdf", "--json")[1])
    assert data["controllability_rank"] == 4 and data["inputs"] == ["F_x"]


def test_models_toml_writes_a_model_file_that_verifies(tmp_path):
    code, out, err = cli("models", URDF / "arm3.urdf", "--toml")
    assert code == 0, err
    assert out == urdf_to_toml(str(URDF / "arm3.urdf"))
    path = tmp_path / "arm3.toml"
    path.write_text(out)
    code, out, err = cli("verify", path, "--json")
    assert code == 0, err
    assert json.loads(out)["model"] == "arm3"


def test_models_describes_a_urdf_with_units():
    code, out, err = cli("models", URDF / "cart-pole.urdf", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["coordinates"] == ["x", "theta"] and data["inputs"] == ["F_x"]
    assert data["parameters"]["pole_mass"] == {"default": 1.0, "unit": "kg"}
    assert data["parameters"]["x_damping"] == {"default": 0.1, "unit": "N s/m"}


def test_load_model_reads_a_urdf_and_its_overlay():
    model = load_model(str(URDF / "acrobot.urdf"))
    assert model.inputs == ("tau_q2",) and model.input_limits == {"tau_q2": 10.0}
    assert {"m1", "m2", "lc1", "lc2", "l1", "I1", "I2", "g"} <= set(model.parameters)
    # The acrobot of the URDF is examples/models/acrobot.toml (angles from the downward vertical).
    ref = load_model(str(URDF.parent / "models" / "acrobot.toml"))
    rng = np.random.default_rng(5)
    p = model.p_vector()
    pr = ref.p_vector()
    for _ in range(10):
        q = rng.uniform(-3, 3, 2)
        a = np.array(model.dynamics.functions["M"](q=q, p=p)["M"])
        b = np.array(ref.dynamics.functions["M"](q=q, p=pr)["M"])
        # the same masses, offsets and inertias about the centres: lc1, lc2, l1 are negative in the URDF (below)
        np.testing.assert_allclose(a, b, rtol=1e-12)


def test_free_motion_of_a_urdf_keeps_its_energy():
    """No damping in acrobot.urdf: T + V is conserved by the free motion (integrated at 1e-12)."""
    code, out, err = cli(
        "simulate",
        URDF / "acrobot.urdf",
        "--controller",
        "none",
        "--initial",
        "q1=1.0,q2=-0.5",
        "--t-end",
        "2",
        "--json",
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["verdict"] == "ok"
    assert abs(data["metrics"]["energy_drift"]) < 1e-8


def test_urdf_conventions_are_stated_in_the_docs_and_replace_a_builtin_name(tmp_path):
    from usmc.commands.models import CONVENTIONS, URDF_CONVENTIONS

    doc = " ".join((URDF.parents[1] / "docs" / "urdf.md").read_text().split())
    for line in URDF_CONVENTIONS:
        assert " ".join(line.split()) in doc, line
    path = tmp_path / "cart-pole.urdf"  # a robot named like the built-in cart-pole
    path.write_text((URDF / "cart-pole.urdf").read_text().replace("cart-pole-urdf", "cart-pole"))
    code, out, err = cli("models", path, "--json")
    assert code == 0, err
    conventions = json.loads(out)["conventions"]
    assert conventions[: len(URDF_CONVENTIONS)] == list(URDF_CONVENTIONS)
    assert not set(CONVENTIONS["cart-pole"]) & set(conventions)


def test_transmissions_give_the_input_map_and_limits():
    """arm3.urdf: the waist's transmission has reduction 50 (joint torque = 50 x input), effort 20 N m."""
    model = load_model(str(URDF / "arm3.urdf"))
    assert model.inputs == ("tau_waist", "tau_shoulder", "tau_elbow")
    B = np.array(model.dynamics.functions["B"](q=np.zeros(3), p=model.p_vector())["B"])
    np.testing.assert_array_equal(B, np.diag([50.0, 1.0, 1.0]))
    assert model.input_limits == {"tau_waist": 20.0 / 50.0, "tau_shoulder": 30.0, "tau_elbow": 12.0}
