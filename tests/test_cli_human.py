"""What the command line prints for people: no dict dumps, whole sentences in --help, --param,
free motion of chain-N conserving energy."""

from __future__ import annotations

import inspect
import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from usmc.cli import app

runner = CliRunner()

IDENTIFY = ["cart-pole", "--data", "examples/data/cart_pole_swing.csv", "--fit", "m_p,J"]
SWEEP = ["cart-pole-theta", "--grid", "theta=-0.5:0.5:3", "--t-end", "1", "--workers", "0"]

#: Every command's human form, and a unit it must show (taken from the model's units).
HUMAN = [
    (["models"], "inputs"),  # a list of names: no quantities
    (["models", "cart-pole"], "kg m^2"),
    (["designs"], "tracked"),  # a list of names: no quantities
    (["verify", "cart-pole"], "theta [rad]"),
    (["dynamics", "cart-pole", "--at", "theta=0.1"], "kg m^2"),
    (["linearize", "cart-pole"], "m/s^2"),
    (["linearize", "rolling-wheel", "--at", "psi_dot=2"], "rad/s"),
    (["audit", "rolling-wheel", "--at", "psi_dot=2"], "rad/s"),
    (["synthesize", "cart-pole-x", "--out", "{tmp}/gains"], "N/rad"),
    (["simulate", "cart-pole-theta", "--t-end", "1"], "rad"),
    (["simulate", "segbot-hw-figure8-sampled", "--t-end", "0.5"], "rad/s"),
    pytest.param(  # about 9 s: the sensor loop runs usmc_update in Python
        ["simulate", "examples/designs/segbot-hw-figure8-sensors.toml", "--sensors", "--t-end", "0.3"],
        "rad/s",
        marks=pytest.mark.slow,
    ),
    (["simulate", "chain-2", "--controller", "none", "--t-end", "0.5", "--initial", "theta1=0.2"], "J"),
    (["identify", *IDENTIFY], "kg m^2"),
    (["sweep", *SWEEP, "--out", "{tmp}/sweep"], "rad"),
]

#: A decimal number as printed (1.89, -3.005e-05, 0.00198924), not part of a word such as theta20.
NUMBER = re.compile(r"(?<![\w.])-?(\d+\.\d+|\d+)(?:e[+-]?\d+)?(?![\w.])")


def _significant_digits(mantissa: str) -> int:
    return len(mantissa.replace(".", "").lstrip("0")) or 1


def _invoke(args, tmp_path, **kwargs):
    out = runner.invoke(app, [a.replace("{tmp}", str(tmp_path)) for a in args], **kwargs)
    assert out.exit_code == 0, out.output
    return out.stdout


@pytest.mark.parametrize("args, unit", HUMAN, ids=lambda a: " ".join(a[:2]) if isinstance(a, list) else None)
def test_human_output_is_tables_of_rounded_numbers_with_units(args, unit, tmp_path):
    text = _invoke(args, tmp_path)
    assert "{'" not in text and "'}" not in text, text  # no dict dumps
    assert not re.search(r"\[\s*-?[\d.]+(e[+-]?\d+)?\s*[,\]]", text), text  # no list dumps ([0.57, 4.14])
    assert "\x1b[" not in text  # no colour codes when stdout is not a terminal
    # rounded: at most 6 significant digits (1.89, not 1.8900000000000001)
    long = [m.group(0) for m in NUMBER.finditer(text) if _significant_digits(m.group(1)) > 6]
    assert not long, long
    assert unit in text
    assert all(len(line) <= 100 for line in text.splitlines() if not line.startswith("wrote ")), text


def _json(args, tmp_path):
    return json.loads(_invoke([*args, "--json"], tmp_path))


def _rows(text: str, title: str, header_lines: int = 1) -> dict:
    """Rows of the table titled ``title`` (a line of its own) by their first cell: the other cells."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(title)) + 2 + header_lines
    rows: dict = {}
    for line in lines[start:]:
        if not line.strip() or set(line.strip()) == {"\u2500"}:
            if rows:
                break
            continue
        cells = re.split(r"\s{2,}", line.strip())
        rows[cells[0]] = cells[1:]
    return rows


def _value(cell: str) -> float:
    return float(cell.split()[0])


def _close(shown: str, exact: float, digits: int) -> None:
    """``shown`` is ``exact`` rounded to ``digits`` significant digits."""
    assert _value(shown) == pytest.approx(exact, rel=0.5 * 10.0 ** (1 - digits), abs=1e-300), (shown, exact)


def test_verify_shows_the_json_figures_rounded(tmp_path):
    text = _invoke(["verify", "cart-pole"], tmp_path)
    data = _json(["verify", "cart-pole"], tmp_path)
    rows = _rows(text, "verify cart-pole")
    for check in data["checks"]:
        result, value, *_ = rows[check["name"]]
        assert result == ("PASS" if check["passed"] else "FAIL")
        _close(value, check["value"], 4)


def test_dynamics_and_linearize_show_the_json_matrices_rounded(tmp_path):
    args = ["dynamics", "cart-pole", "--at", "theta=0.1"]
    text, data = _invoke(args, tmp_path), _json(args, tmp_path)
    M = _rows(text, "M(q): mass matrix")
    _close(M["x"][1], data["M"][0][1], 5)
    _close(M["x"][1], -1.0 * 0.7 / 2 * np.cos(0.1), 5)  # -m_p l/2 cos(theta), m_p = 1 kg, l = 0.7 m
    assert M["x"][1].endswith(" kg m") and M["theta"][1].endswith(" kg m^2")
    q_ddot = _rows(text, "q_ddot: accelerations")
    _close(q_ddot["theta"][0], data["q_ddot"][1], 5)
    assert q_ddot["theta"][1] == "rad/s^2" and q_ddot["x"][1] == "m/s^2"

    args = ["linearize", "cart-pole"]
    text, data = _invoke(args, tmp_path), _json(args, tmp_path)
    A = _rows(text, "A = df/dx")
    assert A["theta_dot"][-1] == "1/s^2" and A["x_dot"][-1] == "m/s^2"
    _close(A["theta_dot"][1], data["A"][3][1], 5)
    B = _rows(text, "B = df/du")
    _close(B["x_dot"][0], data["B"][2][0], 5)
    assert B["x_dot"][1] == "1/kg"


def test_audit_shows_the_json_ranks(tmp_path):
    args = ["audit", "rolling-wheel", "--at", "psi_dot=2"]
    text, data = _invoke(args, tmp_path), _json(args, tmp_path)
    depths = _rows(text, "Lie-bracket accessibility rank by depth")
    assert [int(depths[str(d)][0]) for d in range(1, data["depth"] + 1)] == data["rank_by_depth"]
    modes = _rows(text, "uncontrollable modes (PBH)")
    assert modes["0"][1] == "theta 1, phi_dot 0.25"  # theta + phi_dot/4: the lean-heading coupling
    assert data["uncontrollable_modes"][0]["left_eigenvector"] == {"theta": 1.0, "phi_dot": 0.25}


def test_synthesize_shows_the_gains_json_rounded(tmp_path):
    text = _invoke(["synthesize", "cart-pole-x", "--out", str(tmp_path / "g")], tmp_path)
    data = json.loads((tmp_path / "g" / "gains.json").read_text())
    K = _rows(text, "K_linearized", header_lines=2)
    for j in range(4):
        _close(K["F"][j], data["K_linearized"][0][j], 5)
    head = text.splitlines()[text.splitlines().index(next(x for x in text.splitlines() if x.startswith("K_lin"))) + 2]
    assert head.split() == ["N/m", "N/rad", "N", "s/m", "N", "s/rad"]  # gains per state unit
    eig = re.search(r"eigenvalues of sym\(Kd\): ([^ ]+), ([^ ]+) ", text)
    assert eig is not None
    _close(eig.group(1).rstrip(","), data["sym_Kd_eigenvalues"][0], 6)
    loops = _rows(text, "closed-loop stability")
    assert loops["sampled at 100 Hz"][0] == data["sampled"]["verdict"]
    _close(loops["sampled at 100 Hz"][1], data["sampled"]["spectral_radius"], 6)


def test_identify_and_sweep_show_the_json_rounded(tmp_path):
    text, data = _invoke(["identify", *IDENTIFY], tmp_path), _json(["identify", *IDENTIFY], tmp_path)
    J = _rows(text, "fitted parameters of cart-pole")["J"]
    _close(J[0], data["parameters"]["J"]["value"], 6)
    _close(J[1], data["parameters"]["J"]["stderr"], 4)
    assert J[-1] == "kg m^2"

    text = _invoke(["sweep", *SWEEP, "--out", str(tmp_path / "a")], tmp_path)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    worst = _rows(text, "worst run by metric")["usmc"]
    _close(worst[-1], summary["controllers"]["usmc"]["worst_case"]["value"], 4)
    assert worst[-1].endswith(" rad") and worst[1] == "theta = 0.5 rad"


def test_pipe_output_has_a_fixed_width_whatever_the_environment(tmp_path):
    # A 42-state A matrix is split by columns; COLUMNS and FORCE_COLOR do not reach a pipe.
    text = _invoke(["linearize", "chain-20"], tmp_path, env={"COLUMNS": "30", "FORCE_COLOR": "1"})
    assert "\x1b[" not in text
    assert max(len(line) for line in text.splitlines()) <= 100
    titles = [line for line in text.splitlines() if line.startswith("A = df/dx (columns")]
    assert len(titles) > 1 and titles[-1].endswith(" of 42)")


def _paragraphs(doc: str) -> list[str]:
    return [" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n") if p.strip()]


@pytest.mark.parametrize("name", ["synthesize", "simulate", "verify", "audit", "report", "identify"])
def test_help_has_whole_paragraphs_and_flags_as_flags(name):
    command = next(c for c in app.registered_commands if (c.name or c.callback.__name__) == name)
    out = runner.invoke(app, [name, "--help"], terminal_width=400, env={"COLUMNS": "400"})
    assert out.exit_code == 0
    text = " ".join(out.output.split())
    for paragraph in _paragraphs(command.callback.__doc__):
        # markdown renders `code` without backticks
        assert paragraph.replace("`", "") in text, paragraph
    assert "<bool>" not in out.output
    assert "Example: usmc" in text


def test_param_on_synthesize_changes_the_lqr_target_as_python_control_says(tmp_path):
    control = pytest.importorskip("control")
    from usmc.models import get_model
    from usmc.models.linearise import linearize

    design = "examples/designs/cart-pole-lqr.toml"
    out = runner.invoke(app, ["synthesize", design, "--out", str(tmp_path / "a"), "--param", "Mm=10", "--json"])
    assert out.exit_code == 0, out.output
    data = json.loads((tmp_path / "a" / "gains.json").read_text())
    assert data["controller_parameters"]["Mm"] == 10.0
    lin = linearize(get_model("cart-pole").with_parameters({"Mm": 10.0}), {"theta": 0.0})
    K, _, _ = control.lqr(lin.A, lin.B, np.diag([1.0, 10.0, 1.0, 1.0]), np.diag([0.1]))
    np.testing.assert_allclose(np.array(data["K_lqr"]), K, rtol=1e-8, atol=1e-10)
    base = runner.invoke(app, ["synthesize", design, "--out", str(tmp_path / "b"), "--json"])
    assert abs(json.loads(base.output)["K_lqr"][0][1] - K[0, 1]) > 1.0  # the heavier cart changed it


def test_chain_free_motion_conserves_energy():
    out = runner.invoke(
        app, ["simulate", "chain-3", "--controller", "none", "--t-end", "2", "--initial", "theta1=0.3", "--json"]
    )
    assert out.exit_code == 0, out.output
    m = json.loads(out.output)["metrics"]
    assert m["energy_initial"] > 0 and m["max_abs"]["theta3"] > 0.3  # it moved
    # CVODES at 1e-12: the energy drifts by less than 1e-8 of E(0) over 2 s
    assert m["energy_drift"] < 1e-8
