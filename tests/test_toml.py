"""TOML model files: the restricted parser, one-line errors, and equality with built-ins."""

import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from usmc.errors import ExpressionError, ModelError
from usmc.models import get_model
from usmc.models.expr import parse_assignments, parse_expression
from usmc.models.toml_model import load_model_toml

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "models"

GOOD = """
name = "pendulum"
coordinates = ["q"]
[parameters]
m = 1.0
l = 2.0
g = 9.81
[energy]
kinetic = "0.5*m*l^2*q_dot**2"
potential = "-m*g*l*cos(q)"
[inputs]
names = ["tau"]
map = [["1"]]
"""


def write(tmp_path, text, name="model.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=120)


def test_expression_parser_precedence_and_functions():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    names = {"x": x, "y": y}
    f = ca.Function("f", [x, y], [parse_expression("-x**2 + 2^3*y - atan2(y, x) / sqrt(abs(x)) + pi", names)])
    xv, yv = 1.3, -0.4
    expected = -(xv**2) + 8 * yv - np.arctan2(yv, xv) / np.sqrt(abs(xv)) + np.pi
    assert float(f(xv, yv)) == pytest.approx(expected, rel=1e-14)
    g = ca.Function("g", [x], [parse_expression("2**3**2 + 1e-3*x", names)])
    assert float(g(1.0)) == pytest.approx(2**9 + 1e-3)  # right-associative power


@pytest.mark.parametrize(
    "text,position,message",
    [
        ("x + z", 4, "unknown name 'z'"),
        ("__import__('os')", 0, "call of '__import__' is not allowed"),
        ("x +* 2", 3, "unexpected '\\*'"),
        ("sin(x", 5, "expected '\\)'"),
        ("x $ 2", 2, "unexpected character"),
        ("atan2(x)", 0, "takes 2 argument"),
        ("", 0, "empty expression"),
        ("x.real", 1, "unexpected character"),
    ],
)
def test_expression_errors_carry_positions(text, position, message):
    with pytest.raises(ExpressionError, match=message) as info:
        parse_expression(text, {"x": ca.SX.sym("x")})
    assert info.value.position == position


def test_parse_assignments():
    assert parse_assignments("theta=pi/2, psi_dot=-2e-1") == pytest.approx({"theta": np.pi / 2, "psi_dot": -0.2})
    with pytest.raises(ExpressionError, match="not name=value"):
        parse_assignments("theta")
    with pytest.raises(ExpressionError, match="unknown name 'theta'"):
        parse_assignments("x=theta")


def test_good_file_loads_and_verifies(tmp_path):
    m = load_model_toml(write(tmp_path, GOOD))
    p = m.p_vector()
    assert float(m.dynamics.functions["M"]([0.3], p)) == pytest.approx(4.0)
    assert float(m.dynamics.functions["G"]([0.3], p)) == pytest.approx(9.81 * 2 * np.sin(0.3))


@pytest.mark.parametrize(
    "change,pattern",
    [
        (("l = 2.0", "l = 2.0.0"), r"model\.toml: TOML syntax error: .*line 6, column"),
        (("-m*g*l*cos(q)", "-m*g*L*cos(q)"), r"model\.toml: energy\.potential: position 5: unknown name 'L'"),
        (('map = [["1"]]', 'map = [["1", "0"]]'), r"model\.toml: inputs\.map: must be 1 x 1 .*got 1 rows of 2 columns"),
        (('potential = "-m*g*l*cos(q)"\n', ""), r"model\.toml: missing key 'energy\.potential'"),
        (
            ("0.5*m*l^2*q_dot**2", "__import__('os')"),
            r"model\.toml: energy\.kinetic: position 0: call of '__import__' is not allowed",
        ),
        (("l = 2.0", 'l = "two"'), r"model\.toml: parameters\.l: must be a number, got 'two'"),
        (("0.5*m*l^2*q_dot**2", "0.5*m*l^2*q_dot**2*q_dot"), r"model\.toml: kinetic energy is not quadratic"),
        (('name = "pendulum"', 'name = "pendulum"\ncolour = 1'), r"model\.toml: colour: unknown key"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, change, pattern):
    old, new = change
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ModelError, match=pattern) as info:
        load_model_toml(path)
    assert "\n" not in str(info.value)
    result = run_cli("verify", str(path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith("usmc: error: ")


def test_acrobot_toml_equals_builtin(rng):
    file_model = get_model(str(EXAMPLES / "acrobot.toml"))
    builtin = get_model("acrobot")
    assert file_model.parameters == builtin.parameters
    p = builtin.p_vector()
    for _ in range(20):
        q, qd = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        for name, args in (("M", (q, p)), ("C", (q, qd, p)), ("G", (q, p)), ("B", (q, p))):
            a = np.array(file_model.dynamics.functions[name](*args))
            b = np.array(builtin.dynamics.functions[name](*args))
            assert np.allclose(a, b, atol=1e-13), name


def test_rolling_wheel_toml_equals_builtin(rng):
    file_model = get_model(str(EXAMPLES / "rolling-wheel.toml"))
    builtin = get_model("rolling-wheel")
    assert file_model.eliminated == ("X", "Y")
    p = builtin.p_vector()
    for _ in range(10):
        q, qd = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        for name, args in (("M", (q, p)), ("C", (q, qd, p)), ("G", (q, p)), ("qe_dot", (q, qd, p))):
            a = np.array(file_model.dynamics.functions[name](*args))
            b = np.array(builtin.dynamics.functions[name](*args))
            assert np.allclose(a, b, atol=1e-12), name


def test_model_file_on_the_cli_verifies():
    result = run_cli("verify", str(EXAMPLES / "rolling-wheel.toml"), "--json")
    assert result.returncode == 0, result.stderr
    import json

    data = json.loads(result.stdout)
    assert data["model"] == "rolling-wheel-toml"
    assert {c["name"] for c in data["checks"]} >= {"constraint", "power_neutral"}
