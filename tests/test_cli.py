"""Command line: help, documented JSON keys, exit codes, one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest


def run(*args):
    return subprocess.run([sys.executable, "-m", "usmc", *args], capture_output=True, text=True, timeout=300)


COMMANDS = ["models", "verify", "dynamics", "linearize", "audit", "designs", "synthesize", "simulate", "report"]


@pytest.mark.parametrize("command", [None] + COMMANDS)
def test_help_exits_zero(command):
    result = run(*([command] if command else []), "--help")
    assert result.returncode == 0, result.stderr
    if command:
        assert "Example: usmc" in result.stdout


def test_models_lists_every_builtin():
    result = run("models", "--json")
    names = [row["name"] for row in json.loads(result.stdout)]
    builtins = [
        "cart-pole",
        "segbot-holonomic",
        "rolling-wheel",
        "segbot",
        "segbot-hw",
        "acrobot",
        "pendubot",
        "dc-motor",
    ]
    assert names == builtins + ["chain-N"]


def test_dynamics_json_keys_and_values():
    result = run("dynamics", "cart-pole", "--at", "theta=pi/6,theta_dot=1,F=2", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert {"M", "C", "G", "B", "Cd", "q_ddot", "coordinates"} <= set(data)
    assert data["coordinates"] == ["x", "theta"]
    Mm, mp, l, J, g = 5.0, 1.0, 0.7, 0.2, 9.81
    th, thd = np.pi / 6, 1.0
    M = np.array([[Mm, -0.5 * mp * l * np.cos(th)], [-0.5 * mp * l * np.cos(th), J]])
    rhs = np.array([2.0 - 0.5 * mp * l * np.sin(th) * thd**2, 0.5 * mp * g * l * np.sin(th)])
    assert np.allclose(data["q_ddot"], np.linalg.solve(M, rhs), rtol=1e-12)


def test_linearize_json_keys():
    result = run("linearize", "rolling-wheel", "--at", "psi_dot=2", "--json")
    data = json.loads(result.stdout)
    assert {"state", "inputs", "A", "B", "equilibrium_residual", "controllability_rank"} <= set(data)
    assert data["controllability_rank"] == 5
    assert data["inputs"] == ["tau1", "tau2"]


def test_verify_json_and_exit_code():
    result = run("verify", "cart-pole", "--json")
    assert result.returncode == 0
    data = json.loads(result.stdout)
    assert data["model"] == "cart-pole"
    assert all({"name", "passed", "value", "tolerance"} <= set(c) for c in data["checks"])


@pytest.mark.parametrize(
    "args,message",
    [
        (["verify", "no-such-model"], "unknown model 'no-such-model'"),
        (["linearize", "segbot", "--at", "thta=1"], "no state or input 'thta'"),
        (["linearize", "segbot", "--at", "theta=1+"], "--at: theta: position 8"),
        (["linearize", "segbot", "--at", "theta"], "not name=value"),
        (["dynamics", "segbot", "--param", "R2=1"], "has no parameter 'R2'"),
        (["verify", "missing.toml"], "cannot read model file"),
    ],
)
def test_user_errors_are_one_line_exit_2(args, message):
    result = run(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr


DESIGN_OK = (
    'model = "cart-pole"\n[control]\ntracked = ["x"]\nfree = ["theta"]\n'
    "[gains]\nLambda = [1.0, 1.0]\nKd = [[1.0, 0.0], [0.0, 1.0]]\n"
)


@pytest.mark.parametrize(
    "text,message",
    [
        (None, "unknown design 'no-such-design'"),
        (
            DESIGN_OK.replace('tracked = ["x"]', 'tracked = ["y"]'),
            "control.tracked: model 'cart-pole' has no coordinate 'y'",
        ),
        (DESIGN_OK.replace('free = ["theta"]\n', ""), "missing key 'control.free'"),
        (DESIGN_OK.replace("Lambda = [1.0, 1.0]", "Lambda = [1.0, -2.0]"), "gains.Lambda: entry 1 (theta) is -2"),
        (DESIGN_OK.replace('model = "cart-pole"', 'model = "cart-pol"'), "unknown model 'cart-pol'"),
        (DESIGN_OK.replace("[gains]", "[gains\n"), "TOML syntax error"),
    ],
)
def test_synthesize_errors_exit_2_and_write_nothing(tmp_path, text, message):
    if text is None:
        target = "no-such-design"
    else:
        target = str(tmp_path / "design.toml")
        (tmp_path / "design.toml").write_text(text)
    out = tmp_path / "out"
    result = run("synthesize", target, "--out", str(out))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] in ([], ["design.toml"])


def test_report_cli_writes_a_pdf(tmp_path):
    out = tmp_path / "cp.pdf"
    result = run("report", "cart-pole-theta", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:4] == b"%PDF"
    missing = run("report", "cart-pole-theta", "--out", str(tmp_path / "nope" / "x.pdf"))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1


def test_simulate_plot_writes_a_png(tmp_path):
    out = tmp_path / "run.png"
    result = run("simulate", "segbot-holonomic", "--t-end", "1", "--plot", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
