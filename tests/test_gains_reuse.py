"""``simulate --gains DIR/gains.json`` reuses a synthesis: no second IPOPT match, the same run."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from usmc.cli import app
from usmc.errors import DesignError
from usmc.synth.design import load_design
from usmc.synth.pipeline import synthesize, with_gains
from usmc.synth.run import simulate

DESIGN = "examples/designs/cart-pole-lqr.toml"


@pytest.fixture(scope="module")
def matched():
    design = load_design(DESIGN)
    return design, synthesize(design)


def test_gains_file_reproduces_the_matched_run_without_ipopt(matched, tmp_path, monkeypatch):
    design, syn = matched
    path = tmp_path / "gains.json"
    path.write_text(json.dumps(syn.gains_json()))
    reference = simulate(design, "usmc", synthesis=syn, t_end=3.0)

    import usmc.synth.gains.match as match

    calls = []
    monkeypatch.setattr(match, "match_gains", lambda *a, **k: calls.append(1))  # must not be reached
    result = CliRunner().invoke(app, ["simulate", DESIGN, "--gains", str(path), "--t-end", "3", "--json"])
    assert result.exit_code == 0, result.output
    assert calls == []
    data = json.loads(result.stdout)
    assert data["verdict"] == reference.verdict == "ok"
    for c, v in reference.metrics["max_abs"].items():
        assert data["metrics"]["max_abs"][c] == pytest.approx(v, rel=1e-9, abs=1e-12)


def test_gains_of_another_model_or_shape_are_refused(matched):
    design, syn = matched
    data = syn.gains_json()
    with pytest.raises(DesignError, match="model: is 'segbot'"):
        with_gains(design, {**data, "model": "segbot"})
    with pytest.raises(DesignError, match="Lambda: expected 2 positive"):
        with_gains(design, {**data, "Lambda": [1.0, -1.0]})
    with pytest.raises(DesignError, match="Kd: expected 2 x 2"):
        with_gains(design, {**data, "Kd": [[1.0, 0.0]]})
    again = with_gains(design, data)
    assert again.match is None and np.allclose(again.Kd, syn.Kd) and np.allclose(again.Lambda, syn.Lambda)
