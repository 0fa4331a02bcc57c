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

HUMAN = [
    ["models"],
    ["designs"],
    ["verify", "cart-pole"],
    ["dynamics", "cart-pole", "--at", "theta=0.1"],
    ["linearize", "cart-pole"],
    ["audit", "cart-pole"],
    ["simulate", "cart-pole-theta", "--t-end", "1"],
    ["simulate", "chain-2", "--controller", "none", "--t-end", "0.5", "--initial", "theta1=0.2"],
]


@pytest.mark.parametrize("args", HUMAN, ids=lambda a: " ".join(a[:3]))
def test_human_output_has_no_dict_dumps(args):
    out = runner.invoke(app, args)
    assert out.exit_code == 0, out.output
    assert "{'" not in out.output
    # rounded: no float printed with more than 6 significant digits of noise like 1.8900000000000001
    assert not re.search(r"\d\.\d{12,}", out.output), out.output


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
